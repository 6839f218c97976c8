"""Method layer: the lifts (basis functions), least-squares Koopman fits and NCD itself, independent of gait
and of any file format. Imports the data layer at most."""
