//! Shared helpers for the workspace-level tests (golden vectors live in `sdftrack_core::golden`).
