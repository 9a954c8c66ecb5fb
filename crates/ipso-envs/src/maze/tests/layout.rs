//! Layout tests: the named layouts, parsing, and clear errors for bad layouts.

use crate::maze::layout::{LARGE, UMAZE};
use crate::maze::{LayoutError, MazeLayout};

#[test]
fn named_layouts_have_spec_sizes_and_cells() {
    let l = MazeLayout::large();
    assert_eq!((l.rows(), l.cols()), (9, 12));
    // Row 1 "#OOOO#OOOOO#": (1,5) is a wall, (1,4) and (1,6) are free.
    assert!(l.is_wall(1, 5));
    assert!(l.is_free((1, 4)) && l.is_free((1, 6)));
    // Row 6 "##O#O#O#O###": (6,1) wall, (6,2) free.
    assert!(l.is_wall(6, 1) && l.is_free((6, 2)));
    // Hand count of 'O' in LARGE.
    assert_eq!(
        l.free_cells().len(),
        LARGE.chars().filter(|&c| c == 'O').count()
    );
    assert_eq!(l.free_cells().len(), 46);
    let m = MazeLayout::medium();
    assert_eq!((m.rows(), m.cols()), (8, 8));
    let u = MazeLayout::umaze();
    assert_eq!((u.rows(), u.cols()), (5, 5));
    assert_eq!(
        u.free_cells(),
        vec![(1, 1), (1, 2), (1, 3), (2, 3), (3, 1), (3, 2), (3, 3)]
    );
    assert_eq!(MazeLayout::named("medium").unwrap(), m);
    assert_eq!(MazeLayout::parse(&l.to_text()).unwrap(), l);
}

#[test]
fn outside_the_grid_is_wall_and_points_round_to_cells() {
    let u = MazeLayout::umaze();
    assert!(u.is_wall(-1, 2) && u.is_wall(2, 5) && u.is_wall(5, 0));
    assert_eq!(u.cell_of([1.49, 2.51]), Some((1, 3)));
    assert_eq!(u.cell_of([-0.6, 1.0]), None);
    assert!(u.is_free_point([1.2, 1.8]));
    assert!(!u.is_free_point([2.0, 1.0]));
    assert!(!u.is_free_point([f64::NAN, 1.0]));
}

#[test]
fn parse_tolerates_blank_edges_and_trailing_spaces() {
    let l = MazeLayout::parse("\n\n#####  \r\n#OOO#\n#####\n\n").unwrap();
    assert_eq!((l.rows(), l.cols()), (3, 5));
    assert_eq!(l.free_cells(), vec![(1, 1), (1, 2), (1, 3)]);
}

#[test]
fn bad_layouts_give_clear_errors() {
    assert_eq!(MazeLayout::parse(" \n\n"), Err(LayoutError::Empty));
    assert_eq!(
        MazeLayout::parse("#####\n#OO#\n#####"),
        Err(LayoutError::Ragged {
            line: 2,
            found: 4,
            expected: 5
        })
    );
    assert_eq!(
        MazeLayout::parse("#####\n#O.O#\n#####"),
        Err(LayoutError::UnknownChar {
            ch: '.',
            line: 2,
            col: 3
        })
    );
    assert_eq!(
        MazeLayout::parse("#####\n#OOOO\n#####"),
        Err(LayoutError::OpenBorder { row: 2, col: 5 })
    );
    assert_eq!(
        MazeLayout::parse("###\n###\n###"),
        Err(LayoutError::TooFewFree(0))
    );
    assert_eq!(
        MazeLayout::parse("###\n#O#\n###"),
        Err(LayoutError::TooFewFree(1))
    );
    assert_eq!(
        MazeLayout::parse("##\n##"),
        Err(LayoutError::TooSmall { rows: 2, cols: 2 })
    );
    assert_eq!(
        MazeLayout::parse("#####\n#O#O#\n#####"),
        Err(LayoutError::Disconnected(2))
    );
    assert!(matches!(
        MazeLayout::named("huge"),
        Err(LayoutError::UnknownName(_))
    ));
    let msg = MazeLayout::parse("#####\n#O.O#\n#####")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("'.'") && msg.contains("line 2"), "{msg}");
}

#[test]
fn layout_files_load_and_missing_files_error() {
    let dir = std::env::temp_dir().join(format!("ipso-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("u.txt");
    std::fs::write(&f, UMAZE).unwrap();
    assert_eq!(MazeLayout::from_file(&f).unwrap(), MazeLayout::umaze());
    assert_eq!(
        MazeLayout::named_or_file(f.to_str().unwrap()).unwrap(),
        MazeLayout::umaze()
    );
    let missing = dir.join("nope.txt");
    assert!(matches!(
        MazeLayout::from_file(&missing),
        Err(LayoutError::Io { .. })
    ));
    assert!(matches!(
        MazeLayout::named_or_file(missing.to_str().unwrap()),
        Err(LayoutError::UnknownName(_))
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}
