//! Figure-1-style pictures: the same maze, obstacle, start and goal drawn once per method,
//! each panel with that method's executed path, panels side by side (left to right in the
//! order given; the paper's Figure 1 shows policy, planner and IPSO).

use ipso_envs::maze::{
    Cell, LineStyle, MazeFigure, MazeLayout, PALETTE, Point, RenderError, side_by_side,
};

/// One panel: a method's executed path.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel<'a> {
    /// The executed path, start included.
    pub path: &'a [Point],
    /// Whether the method reached the goal (failed paths are drawn dashed-faint).
    pub success: bool,
}

/// Colour of panel `i` (blue, orange, green, … from the shared palette).
pub fn panel_color(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

/// Draw the panels of one trial side by side.
pub fn figure1(
    layout: &MazeLayout,
    obstacles: &[Cell],
    start: Cell,
    goal: Cell,
    panels: &[Panel<'_>],
) -> Result<image::RgbImage, RenderError> {
    let mut images = Vec::with_capacity(panels.len());
    for (i, p) in panels.iter().enumerate() {
        let style = LineStyle {
            color: panel_color(i),
            width: 0.09,
            alpha: if p.success { 1.0 } else { 0.75 },
        };
        images.push(
            MazeFigure::new(layout)
                .obstacles(obstacles.iter().copied())
                .path_styled(p.path, style)
                .start(MazeLayout::centre(start))
                .goal(MazeLayout::centre(goal))
                .render()?,
        );
    }
    Ok(side_by_side(&images, 12))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_panel_per_method_each_with_its_own_colour() {
        let l = MazeLayout::umaze();
        let path_a = [[1.0, 1.0], [1.0, 3.0]];
        let path_b = [[1.0, 1.0], [3.0, 1.0]];
        let img = figure1(
            &l,
            &[],
            (1, 1),
            (1, 3),
            &[
                Panel {
                    path: &path_a,
                    success: true,
                },
                Panel {
                    path: &path_b,
                    success: true,
                },
            ],
        )
        .unwrap();
        let w = l.cols() as u32 * 40;
        assert_eq!(img.dimensions(), (2 * w + 12, l.rows() as u32 * 40));
        // Row 1, column 2: on path A in panel 0; panel 1 has nothing there.
        let (x, y) = (100, 60);
        assert_eq!(img.get_pixel(x, y).0, panel_color(0));
        assert_ne!(img.get_pixel(w + 12 + x, y).0, panel_color(1));
        // Row 2, column 1 on path B in panel 1 only.
        let (x, y) = (60, 100);
        assert_eq!(img.get_pixel(w + 12 + x, y).0, panel_color(1));
    }
}
