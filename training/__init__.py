"""Training: the reference-motion library, learning and export of controller bundles."""

# sim_backend picks the headless OpenGL backend (EGL), which must happen before mujoco is first imported.
import sim_backend  # noqa: F401
