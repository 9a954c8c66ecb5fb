//! Reading and writing Zarr v2 arrays.
