//! Maze pictures in the style of the reference paper's Figure 1: walls black, free cells
//! white, obstacles red, start and goal marked, the executed path as a solid line and any
//! number of sampled sequences drawn faintly. Anti-aliased drawing on a float canvas, encoded
//! as PNG with the `image` crate.

use std::path::Path;

use thiserror::Error;

use super::layout::{Cell, MazeLayout, Point};
use super::raster::Canvas;

/// An sRGB colour.
pub type Rgb = [u8; 3];

/// Ten distinguishable colours (matplotlib's tab10), for several paths in one picture.
pub const PALETTE: [Rgb; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
    [214, 39, 40],
];

const WALL: Rgb = [25, 25, 25];
const FREE: Rgb = [255, 255, 255];
const GRID: Rgb = [228, 228, 228];
const OBSTACLE: Rgb = [214, 39, 40];
const PATH: Rgb = [31, 119, 180];
const SAMPLE: Rgb = [255, 127, 14];
const START: Rgb = [44, 160, 44];
const GOAL: Rgb = [148, 103, 189];

/// Why a figure could not be drawn or written.
#[derive(Debug, Error)]
pub enum RenderError {
    /// Pixels per cell out of range.
    #[error("pixels per cell must be in 4..=200, got {0}")]
    Scale(u32),
    /// The PNG could not be written.
    #[error("cannot write PNG {path}: {reason}")]
    Write {
        /// The file.
        path: String,
        /// Why, as text.
        reason: String,
    },
}

/// How a polyline is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineStyle {
    /// Colour.
    pub color: Rgb,
    /// Line width in cells.
    pub width: f64,
    /// Opacity in [0, 1].
    pub alpha: f64,
}

impl LineStyle {
    /// The executed path: solid blue.
    pub const PATH: Self = Self {
        color: PATH,
        width: 0.08,
        alpha: 1.0,
    };
    /// A sampled sequence: thin, faint orange.
    pub const SAMPLE: Self = Self {
        color: SAMPLE,
        width: 0.045,
        alpha: 0.3,
    };
}

/// Which marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MarkerKind {
    Start,
    Goal,
}

/// A maze picture, built step by step and then rendered or saved.
#[derive(Debug, Clone)]
pub struct MazeFigure<'a> {
    layout: &'a MazeLayout,
    px_per_cell: u32,
    grid: bool,
    obstacles: Vec<Cell>,
    lines: Vec<(Vec<Point>, LineStyle, u8)>,
    markers: Vec<(MarkerKind, Point, Rgb)>,
}

impl<'a> MazeFigure<'a> {
    /// An empty picture of `layout` at 40 pixels per cell.
    pub fn new(layout: &'a MazeLayout) -> Self {
        Self {
            layout,
            px_per_cell: 40,
            grid: true,
            obstacles: Vec::new(),
            lines: Vec::new(),
            markers: Vec::new(),
        }
    }

    /// Pixels per cell (4..=200; default 40).
    pub fn pixels_per_cell(mut self, px: u32) -> Self {
        self.px_per_cell = px;
        self
    }

    /// Draw faint grid lines between free cells (default on).
    pub fn grid(mut self, on: bool) -> Self {
        self.grid = on;
        self
    }

    /// Obstacle cells, filled red.
    pub fn obstacles(mut self, cells: impl IntoIterator<Item = Cell>) -> Self {
        self.obstacles.extend(cells);
        self
    }

    /// The executed path (solid line, drawn above the samples).
    pub fn path(self, points: &[Point]) -> Self {
        self.path_styled(points, LineStyle::PATH)
    }

    /// A path in a given style (drawn above the samples).
    pub fn path_styled(mut self, points: &[Point], style: LineStyle) -> Self {
        self.lines.push((points.to_vec(), style, 1));
        self
    }

    /// One sampled sequence of positions (faint, below the paths).
    pub fn sample(self, points: &[Point]) -> Self {
        self.sample_styled(points, LineStyle::SAMPLE)
    }

    /// Several sampled sequences of positions (faint, below the paths).
    pub fn samples<P: AsRef<[Point]>>(mut self, seqs: &[P]) -> Self {
        for s in seqs {
            self = self.sample(s.as_ref());
        }
        self
    }

    /// A sampled sequence in a given style (below the paths).
    pub fn sample_styled(mut self, points: &[Point], style: LineStyle) -> Self {
        self.lines.push((points.to_vec(), style, 0));
        self
    }

    /// Mark the start (filled green disc).
    pub fn start(self, p: Point) -> Self {
        self.start_colored(p, START)
    }

    /// Mark a start in a given colour.
    pub fn start_colored(mut self, p: Point, color: Rgb) -> Self {
        self.markers.push((MarkerKind::Start, p, color));
        self
    }

    /// Mark the goal (a ring with a centre dot, purple).
    pub fn goal(self, p: Point) -> Self {
        self.goal_colored(p, GOAL)
    }

    /// Mark a goal in a given colour.
    pub fn goal_colored(mut self, p: Point, color: Rgb) -> Self {
        self.markers.push((MarkerKind::Goal, p, color));
        self
    }

    /// Draw the picture: width = cols x px, height = rows x px.
    pub fn render(&self) -> Result<image::RgbImage, RenderError> {
        let px = self.px_per_cell;
        if !(4..=200).contains(&px) {
            return Err(RenderError::Scale(px));
        }
        let (rows, cols) = (self.layout.rows(), self.layout.cols());
        let mut cv = Canvas::new(cols * px as usize, rows * px as usize, px as f64);
        for r in 0..rows {
            for c in 0..cols {
                let wall = self.layout.is_wall(r as i64, c as i64);
                cv.fill_cell(r, c, if wall { WALL } else { FREE });
            }
        }
        if self.grid {
            cv.grid_lines(self.layout, GRID);
        }
        for &(r, c) in &self.obstacles {
            if r < rows && c < cols {
                cv.fill_cell(r, c, OBSTACLE);
            }
        }
        for layer in [0u8, 1] {
            for (pts, style, _) in self.lines.iter().filter(|l| l.2 == layer) {
                cv.polyline(pts, *style);
            }
        }
        for &(kind, p, color) in &self.markers {
            match kind {
                MarkerKind::Start => {
                    cv.disc(p, 0.2, [255, 255, 255], 1.0);
                    cv.disc(p, 0.16, color, 1.0);
                }
                MarkerKind::Goal => {
                    cv.ring(p, 0.26, 0.07, [255, 255, 255], 1.0, 0.04);
                    cv.ring(p, 0.26, 0.07, color, 1.0, 0.0);
                    cv.disc(p, 0.08, color, 1.0);
                }
            }
        }
        Ok(cv.into_image())
    }

    /// Render and write a PNG (always PNG, whatever the file's extension); missing parent
    /// directories are created.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<(), RenderError> {
        save_image_png(&self.render()?, path)
    }
}

/// Panels laid out left to right on a white background, `gap` pixels apart (heights may
/// differ; shorter panels are top-aligned).
pub fn side_by_side(panels: &[image::RgbImage], gap: u32) -> image::RgbImage {
    let n = panels.len() as u32;
    let width = panels.iter().map(|p| p.width()).sum::<u32>() + gap * n.saturating_sub(1);
    let height = panels.iter().map(|p| p.height()).max().unwrap_or(0);
    let mut out = image::RgbImage::from_pixel(width.max(1), height.max(1), image::Rgb(FREE));
    let mut x0 = 0;
    for p in panels {
        for (x, y, px) in p.enumerate_pixels() {
            out.put_pixel(x0 + x, y, *px);
        }
        x0 += p.width() + gap;
    }
    out
}

/// Write an image as PNG (whatever the file's extension) through [`crate::atomic`]; missing
/// parent directories are created and no partial file is left.
pub fn save_image_png(img: &image::RgbImage, path: impl AsRef<Path>) -> Result<(), RenderError> {
    let path = path.as_ref();
    let err = |e: &dyn std::fmt::Display| RenderError::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let mut bytes = Vec::new();
    let enc = image::codecs::png::PngEncoder::new(&mut bytes);
    img.write_with_encoder(enc).map_err(|e| err(&e))?;
    crate::atomic::write(path, bytes).map_err(|e| err(&e.source))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(img: &image::RgbImage, p: Point, px: u32) -> [u8; 3] {
        let x = ((p[1] + 0.5) * px as f64) as u32;
        let y = ((p[0] + 0.5) * px as f64) as u32;
        img.get_pixel(x, y).0
    }

    #[test]
    fn panels_sit_side_by_side_with_a_white_gap() {
        let a = image::RgbImage::from_pixel(3, 2, image::Rgb([1, 2, 3]));
        let b = image::RgbImage::from_pixel(2, 4, image::Rgb([9, 8, 7]));
        let img = side_by_side(&[a, b], 5);
        assert_eq!(img.dimensions(), (3 + 5 + 2, 4));
        assert_eq!(img.get_pixel(2, 1).0, [1, 2, 3]);
        assert_eq!(img.get_pixel(2, 3).0, FREE, "below the shorter panel");
        assert_eq!(img.get_pixel(5, 0).0, FREE, "in the gap");
        assert_eq!(img.get_pixel(8, 3).0, [9, 8, 7]);
    }

    #[test]
    fn colours_land_where_they_belong() {
        let l = MazeLayout::umaze();
        let img = MazeFigure::new(&l)
            .obstacles([(1, 3)])
            .path(&[[3.0, 1.0], [3.0, 3.0]])
            .start([3.0, 1.0])
            .goal([1.0, 1.0])
            .render()
            .unwrap();
        assert_eq!(img.dimensions(), (5 * 40, 5 * 40));
        assert_eq!(at(&img, [0.0, 0.0], 40), WALL);
        assert_eq!(at(&img, [2.0, 1.0], 40), WALL);
        assert_eq!(at(&img, [1.2, 2.2], 40), FREE);
        assert_eq!(at(&img, [1.0, 3.0], 40), OBSTACLE);
        assert_eq!(at(&img, [3.0, 2.0], 40), PATH);
        assert_eq!(at(&img, [3.0, 1.0], 40), START);
        assert_eq!(at(&img, [1.0, 1.0], 40), GOAL); // centre dot
        assert_eq!(at(&img, [1.0, 1.0 + 0.26], 40), GOAL); // on the ring
    }

    #[test]
    fn samples_are_faint_and_joints_not_darker() {
        let l = MazeLayout::umaze();
        let img = MazeFigure::new(&l)
            .grid(false)
            .sample(&[[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]])
            .render()
            .unwrap();
        let mid = at(&img, [1.0, 1.5], 40);
        let joint = at(&img, [1.0, 2.0], 40);
        // Faint: between white and the sample colour.
        assert!(mid[2] < 255 && mid[2] > SAMPLE[2], "{mid:?}");
        assert_eq!(mid, joint);
    }

    #[test]
    fn bad_scale_and_unwritable_path_are_errors() {
        let l = MazeLayout::umaze();
        assert!(matches!(
            MazeFigure::new(&l).pixels_per_cell(0).render(),
            Err(RenderError::Scale(0))
        ));
        // Missing directories are created, but a path under a plain file cannot be written.
        let file = std::env::temp_dir().join(format!("ipso-render-{}", std::process::id()));
        std::fs::write(&file, b"not a directory").unwrap();
        let bad = file.join("x.png");
        let e = MazeFigure::new(&l).save_png(&bad).unwrap_err();
        assert!(e.to_string().contains(&*bad.to_string_lossy()), "{e}");
        std::fs::remove_file(&file).unwrap();
    }
}
