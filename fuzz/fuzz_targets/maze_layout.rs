//! A maze layout file (`--layout FILE`): parsed, written back and parsed again to the same
//! layout, searched (distances from the first free cell) and given to the environment.
#![no_main]

use ipso_envs::maze::path::bfs_distances;
use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(layout) = MazeLayout::parse(text) else {
        return;
    };
    let again = MazeLayout::parse(&layout.to_text()).expect("a layout's own text parses");
    assert_eq!(again, layout);
    if let Some(&first) = layout.free_cells().first() {
        let d = bfs_distances(&layout, first);
        assert_eq!(d.len(), layout.rows() * layout.cols());
    }
    let _ = MazeEnv::new(layout, MazeParams::default());
});
