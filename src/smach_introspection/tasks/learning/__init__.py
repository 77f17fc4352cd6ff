"""The steps of learning a task graph from whole-task demonstrations; ``tasks.task_learning``
runs them in order."""
