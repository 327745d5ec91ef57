"""The runner: jobs, their keys and code versions, the results cache, claims, backends (task-agnostic)."""
