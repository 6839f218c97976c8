"""``python -m ncd_ros.cli``: the same entry point as the ``ncd`` console script."""

from ncd_ros.cli import main

raise SystemExit(main())
