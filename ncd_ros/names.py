"""Names shared by the library and the command line, in a module that imports nothing.

The ``ncd`` parser lists joints, topics, storages and the choices of its options from here, so ``ncd --help``
(and every subcommand's ``--help``) starts without loading numpy, scipy or scikit-learn. The tables behind the
choices (``bag_io.STORAGES``, ``synth.PRESETS``, ``benchmark.METHODS``) stay beside their code; a test checks
that their keys are these names.
"""

JOINT_NAMES = ("left_hip", "left_knee", "right_hip", "right_knee")
SIDES = ("left", "right")
EVENT_KINDS = ("heel_strike", "toe_off")
EVENT_NAMES = tuple(f"{side}_{kind}" for side in SIDES for kind in EVENT_KINDS)

JOINT_TOPIC = "/joint_states"
BAG_STORAGES = ("mcap", "sqlite3")  # rosbag2 storage plugins the bag writer supports
WALKER_PRESETS = ("normal", "slow", "asymmetric", "impaired")  # synthetic walkers (ncd_ros.synth)
BENCHMARK_METHODS = ("ncd", "kinematic", "oscillator", "hmm", "supervised")  # ncd_ros.benchmark.METHODS
