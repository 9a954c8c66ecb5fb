//! The `ipso` command-line tool as a library: the subcommands' implementations (`cmd`), so
//! that the binary, the fuzz targets (`fuzz/`) and tests share the config and methods readers.

pub mod cmd;
