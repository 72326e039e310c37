"""Plain-Python references of the task transitions, written from each task's rules."""
