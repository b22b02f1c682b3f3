"""The model: robots (mass matrix, gravity, kinematics), paths r(s) or q(s), their data files
and URDF; the first stage of the pipeline (docs/architecture.md)."""
