"""What is done with a certified plan: tracking simulation and plots (docs/architecture.md)."""
