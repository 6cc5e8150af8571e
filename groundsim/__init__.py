"""groundsim package."""
