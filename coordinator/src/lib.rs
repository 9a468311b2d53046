//! `coordinator`: computes the plan from the slices, splits the BTF into
//! tiles, leases them to workers and persists job state. Built by the
//! cluster issue; it will depend on `planner`, `btfio` and `proto`, never on
//! `worker`.
