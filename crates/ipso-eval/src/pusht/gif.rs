//! Animated GIFs of PushT trials: one visualisation frame (goal, block, agent, obstacles, the
//! action target) per step, at half the 512-pixel canvas, 10 frames per second.

use super::runner::SceneState;
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use ipso_envs::pusht::render::{Scene, render_frame};
use ipso_envs::pusht::{Obstacle, Pose, PushTParams};
use std::path::Path;

/// Write `scenes` as a GIF, atomically (missing parent directories are created).
pub fn write_gif(
    params: &PushTParams,
    goal: Pose,
    obstacles: &[Obstacle],
    scenes: &[SceneState],
    path: &Path,
) -> std::io::Result<()> {
    write_gif_side_by_side(params, goal, obstacles, &[scenes], path)
}

/// Write several runs of one scene side by side, left to right, as one GIF: frame k shows
/// step k of every run, a run that ended sooner holding its last frame.
pub fn write_gif_side_by_side(
    params: &PushTParams,
    goal: Pose,
    obstacles: &[Obstacle],
    runs: &[&[SceneState]],
    path: &Path,
) -> std::io::Result<()> {
    let n = params.world_size as usize;
    let half = n / 2;
    let frame_of = |s: &SceneState| {
        render_frame(&Scene {
            params,
            agent: s.agent,
            block: s.block,
            goal,
            obstacles,
            action: s.action,
        })
    };
    let len = runs.iter().map(|r| r.len()).max().unwrap_or(0);
    let gap = if runs.len() > 1 { 4 } else { 0 };
    let width = runs.len() * half + gap * runs.len().saturating_sub(1);
    let frames: Vec<Frame> = (0..len)
        .map(|k| {
            let mut img =
                RgbaImage::from_pixel(width as u32, half as u32, image::Rgba([255, 255, 255, 255]));
            for (r, run) in runs.iter().enumerate() {
                let Some(scene) = run.get(k).or(run.last()) else {
                    continue;
                };
                let rgb = frame_of(scene);
                let left = r * (half + gap);
                for y in 0..half {
                    for x in 0..half {
                        let i = ((2 * y) * n + 2 * x) * 3;
                        let px = image::Rgba([rgb[i], rgb[i + 1], rgb[i + 2], 255]);
                        img.put_pixel((left + x) as u32, y as u32, px);
                    }
                }
            }
            Frame::from_parts(img, 0, 0, Delay::from_numer_denom_ms(100, 1))
        })
        .collect();
    // Encode in memory (the encoder writes its trailer when dropped, unchecked), then write
    // the bytes atomically: a failed write leaves no partial GIF and names the file.
    let mut bytes = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 20);
        enc.set_repeat(Repeat::Infinite)
            .map_err(std::io::Error::other)?;
        enc.encode_frames(frames).map_err(std::io::Error::other)?;
    }
    ipso_envs::atomic::write(path, bytes)
        .map_err(|e| std::io::Error::new(e.source.kind(), e.to_string()))
}
