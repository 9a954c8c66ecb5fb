//! Maze layouts: the grid of wall and free cells, the three named layouts of the spec, and
//! parsing of the `#` (wall) / `O` (free) text notation with clear errors.
//!
//! Coordinates are (row, col) in cell units; cell centres sit at integers, and cell (r, c)
//! occupies the closed square [r - 0.5, r + 0.5] x [c - 0.5, c + 0.5]. A point belongs to the
//! cell of its rounded coordinates.

use std::collections::VecDeque;
use std::path::Path;

use thiserror::Error;

/// A grid cell as (row, col).
pub type Cell = (usize, usize);

/// A point as (row, col) in cell units.
pub type Point = [f64; 2];

/// The D4RL maze2d "large" layout (9 x 12), the default.
pub const LARGE: &str = "\
############
#OOOO#OOOOO#
#O##O#O#O#O#
#OOOOOO#OOO#
#O####O###O#
#OO#O#OOOOO#
##O#O#O#O###
#OO#OOO#OOO#
############";

/// The D4RL maze2d "medium" layout (8 x 8).
pub const MEDIUM: &str = "\
########
#OO##OO#
#OO#OOO#
##OOO###
#OO#OOO#
#O#OO#O#
#OOO#OO#
########";

/// The D4RL maze2d "umaze" layout (5 x 5).
pub const UMAZE: &str = "\
#####
#OOO#
###O#
#OOO#
#####";

/// Why a layout could not be built.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum LayoutError {
    /// The text holds no rows.
    #[error("the maze layout is empty")]
    Empty,
    /// Rows differ in length.
    #[error("ragged maze layout: line {line} has {found} cells, the first row has {expected}")]
    Ragged {
        /// 1-based line number in the text.
        line: usize,
        /// Cells in that row.
        found: usize,
        /// Cells in the first row.
        expected: usize,
    },
    /// A character other than `#` or `O`.
    #[error(
        "unknown character {ch:?} at line {line}, column {col} (use '#' for walls, 'O' for free cells)"
    )]
    UnknownChar {
        /// The character.
        ch: char,
        /// 1-based line number in the text.
        line: usize,
        /// 1-based column number.
        col: usize,
    },
    /// Fewer than 3 rows or 3 columns (no room for a free cell inside a wall border).
    #[error("maze layout is {rows} x {cols}; it needs at least 3 x 3")]
    TooSmall {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// A free cell on the outer border (the agent could leave the grid).
    #[error(
        "open border: free cell at row {row}, column {col} (1-based) lies on the edge; the border must be walls"
    )]
    OpenBorder {
        /// 1-based row number.
        row: usize,
        /// 1-based column number.
        col: usize,
    },
    /// Fewer than two free cells (start and goal must differ).
    #[error("maze layout has {0} free cells; it needs at least 2")]
    TooFewFree(usize),
    /// The free cells are not all connected (some goals would be unreachable).
    #[error("free cells form {0} disconnected regions; every free cell must be reachable")]
    Disconnected(usize),
    /// A name that is not one of the built-in layouts.
    #[error(
        "unknown maze layout {0:?} (expected large, medium, umaze, or a path to a layout file)"
    )]
    UnknownName(String),
    /// A layout file could not be read.
    #[error("cannot read maze layout file {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error, as text.
        reason: String,
    },
}

/// A rectangular maze: walls and free cells, with a closed wall border and connected free cells.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MazeLayout {
    rows: usize,
    cols: usize,
    /// Row-major, `true` = wall.
    walls: Vec<bool>,
}

impl MazeLayout {
    /// The "large" layout (default).
    pub fn large() -> Self {
        Self::parse(LARGE).expect("built-in layout is valid")
    }

    /// The "medium" layout.
    pub fn medium() -> Self {
        Self::parse(MEDIUM).expect("built-in layout is valid")
    }

    /// The "umaze" layout.
    pub fn umaze() -> Self {
        Self::parse(UMAZE).expect("built-in layout is valid")
    }

    /// A built-in layout by name: `large`, `medium` or `umaze`.
    pub fn named(name: &str) -> Result<Self, LayoutError> {
        match name {
            "large" => Ok(Self::large()),
            "medium" => Ok(Self::medium()),
            "umaze" | "u-maze" => Ok(Self::umaze()),
            other => Err(LayoutError::UnknownName(other.to_string())),
        }
    }

    /// A built-in name, or else a path to a layout file.
    pub fn named_or_file(spec: &str) -> Result<Self, LayoutError> {
        match Self::named(spec) {
            Ok(l) => Ok(l),
            Err(LayoutError::UnknownName(_)) if Path::new(spec).is_file() => Self::from_file(spec),
            Err(e) => Err(e),
        }
    }

    /// Read a layout file in the `#` / `O` notation.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, LayoutError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| LayoutError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::parse(&text)
    }

    /// Parse the `#` / `O` notation. Trailing whitespace on a line and blank lines before or
    /// after the grid are ignored; a blank line inside the grid is a ragged row.
    pub fn parse(text: &str) -> Result<Self, LayoutError> {
        let lines: Vec<&str> = text.lines().map(str::trim_end).collect();
        let first = lines.iter().position(|l| !l.is_empty());
        let last = lines.iter().rposition(|l| !l.is_empty());
        let (Some(first), Some(last)) = (first, last) else {
            return Err(LayoutError::Empty);
        };
        let mut walls = Vec::new();
        let mut cols = 0;
        for (i, line) in lines[first..=last].iter().enumerate() {
            let line_no = first + i + 1;
            let mut n = 0;
            for (j, ch) in line.chars().enumerate() {
                match ch {
                    '#' => walls.push(true),
                    'O' => walls.push(false),
                    ch => {
                        return Err(LayoutError::UnknownChar {
                            ch,
                            line: line_no,
                            col: j + 1,
                        });
                    }
                }
                n += 1;
            }
            if i == 0 {
                cols = n;
            } else if n != cols {
                return Err(LayoutError::Ragged {
                    line: line_no,
                    found: n,
                    expected: cols,
                });
            }
        }
        let rows = last - first + 1;
        let layout = Self { rows, cols, walls };
        layout.validate()?;
        Ok(layout)
    }

    fn validate(&self) -> Result<(), LayoutError> {
        let (rows, cols) = (self.rows, self.cols);
        if rows < 3 || cols < 3 {
            return Err(LayoutError::TooSmall { rows, cols });
        }
        for r in 0..rows {
            for c in 0..cols {
                let edge = r == 0 || c == 0 || r == rows - 1 || c == cols - 1;
                if edge && !self.walls[r * cols + c] {
                    return Err(LayoutError::OpenBorder {
                        row: r + 1,
                        col: c + 1,
                    });
                }
            }
        }
        let free = self.free_cells();
        if free.len() < 2 {
            return Err(LayoutError::TooFewFree(free.len()));
        }
        let mut region = vec![usize::MAX; rows * cols];
        let mut regions = 0;
        for &(r, c) in &free {
            if region[r * cols + c] != usize::MAX {
                continue;
            }
            let mut queue = VecDeque::from([(r, c)]);
            region[r * cols + c] = regions;
            while let Some(cell) = queue.pop_front() {
                for n in self.free_neighbours(cell) {
                    if region[n.0 * cols + n.1] == usize::MAX {
                        region[n.0 * cols + n.1] = regions;
                        queue.push_back(n);
                    }
                }
            }
            regions += 1;
        }
        if regions > 1 {
            return Err(LayoutError::Disconnected(regions));
        }
        Ok(())
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// True for a wall cell; cells outside the grid count as walls.
    pub fn is_wall(&self, row: i64, col: i64) -> bool {
        if row < 0 || col < 0 || row as usize >= self.rows || col as usize >= self.cols {
            return true;
        }
        self.walls[row as usize * self.cols + col as usize]
    }

    /// True for a free cell inside the grid.
    pub fn is_free(&self, cell: Cell) -> bool {
        !self.is_wall(cell.0 as i64, cell.1 as i64)
    }

    /// All free cells, row-major.
    pub fn free_cells(&self) -> Vec<Cell> {
        (0..self.rows)
            .flat_map(|r| (0..self.cols).map(move |c| (r, c)))
            .filter(|&(r, c)| !self.walls[r * self.cols + c])
            .collect()
    }

    /// The free 4-neighbours of a cell (up, down, left, right order).
    pub fn free_neighbours(&self, cell: Cell) -> impl Iterator<Item = Cell> + '_ {
        let (r, c) = (cell.0 as i64, cell.1 as i64);
        [(r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)]
            .into_iter()
            .filter(|&(nr, nc)| !self.is_wall(nr, nc))
            .map(|(nr, nc)| (nr as usize, nc as usize))
    }

    /// The cell holding a point (its rounded coordinates), or `None` outside the grid.
    pub fn cell_of(&self, p: Point) -> Option<Cell> {
        let (r, c) = (p[0].round(), p[1].round());
        if !(r >= 0.0 && c >= 0.0 && r < self.rows as f64 && c < self.cols as f64) {
            return None;
        }
        Some((r as usize, c as usize))
    }

    /// True when the point lies in a free cell (by rounding).
    pub fn is_free_point(&self, p: Point) -> bool {
        self.cell_of(p).is_some_and(|c| self.is_free(c))
    }

    /// The centre of a cell as a point.
    pub fn centre(cell: Cell) -> Point {
        [cell.0 as f64, cell.1 as f64]
    }

    /// The layout back in `#` / `O` notation, one line per row.
    pub fn to_text(&self) -> String {
        let mut s = String::with_capacity(self.rows * (self.cols + 1));
        for r in 0..self.rows {
            for c in 0..self.cols {
                s.push(if self.walls[r * self.cols + c] {
                    '#'
                } else {
                    'O'
                });
            }
            s.push('\n');
        }
        s
    }
}

impl Default for MazeLayout {
    fn default() -> Self {
        Self::large()
    }
}
