//! `proto`: the gRPC contract between coordinator, workers and clients
//! (tonic + prost). Its services and messages are built by the cluster
//! issue; the crate exists now so the architecture shows in the folders.
