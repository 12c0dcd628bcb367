"""The simulated world: MuJoCo scene, the five tasks and their success checks, rendering."""
