//! `worker`: leases tiles from the coordinator, reconstructs them with the
//! plan's compiled interpolation operator and writes EXR tiles to object
//! storage. Built by the cluster issue; it will depend on `planner`,
//! `btfio` and `proto`, never on `coordinator`.
