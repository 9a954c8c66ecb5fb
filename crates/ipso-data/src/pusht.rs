//! The PushT demonstration store (`pusht_cchi_v7_replay.zarr`).
