"""The problem along one path: exact path coefficients (PathDynamics), limits, the constraint
rows every solver reads and the velocity limit curves (docs/architecture.md)."""
