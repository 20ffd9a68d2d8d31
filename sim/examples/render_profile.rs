//! Where a camera frame's time goes: `cargo run --release -p haptic-sim --example
//! render_profile [FRAMES] [--fast]`. The paper's scene with a jar-sized cylinder, the three
//! cameras at 128×128, the arms moving between frames; first MuJoCo's defaults as
//! mujoco-rs's `MjRenderer` uses them (a new renderer per episode, the model's 640×480
//! offscreen buffer, 4× multisampling, a 2048² shadow map, skybox, reflections and
//! haze), then [`CameraRig`] with one cost removed at a time. Prints ms per frame split
//! into scene update, drawing and read-back, and the set-up per episode.

use std::time::Instant;

use haptic_sim::camera::{CameraRig, RenderSpec};
use haptic_sim::mujoco_rs::prelude::*;
use haptic_sim::mujoco_rs::renderer::MjRenderer;
use haptic_sim::{ObjectSpec, SceneSpec, Shape, Side, Twin};

const CAMERAS: [&str; 3] = ["top", "wrist_left", "wrist_right"];
const SIZE: u32 = 128;

fn scene(render: RenderSpec) -> SceneSpec {
    let jar = ObjectSpec {
        name: "jar".into(),
        shape: Shape::Cylinder {
            radius: 0.035,
            height: 0.09,
        },
        mass: 0.3,
        pos: [0.3, -0.1, 0.045],
        yaw: 0.0,
        friction: 0.8,
        rolling_friction: 1e-4,
        rgba: [0.8, 0.5, 0.1, 1.0],
        fixed: false,
        damage: None,
        surface: None,
        look: haptic_sim::scene::Look::Jar,
        reference: None,
    };
    let mut spec = SceneSpec::paper().with_objects(vec![jar]);
    spec.render = render;
    spec
}

/// Moves both arms a little (so every frame draws a new state).
fn advance(twin: &mut Twin, k: usize) {
    let a = 0.3 * (k as f64 * 0.05).sin();
    for side in [Side::Left, Side::Right] {
        let _ = twin.set_targets(side, [a, -0.5 + a, 0.8, 0.6, 0.0, 0.5]);
    }
    twin.step_n(20);
}

fn main() -> haptic_sim::Result<()> {
    // SAFETY: the first statement of `main`: no other thread exists yet.
    unsafe { haptic_sim::camera::prefer_unthreaded_rasterizer() };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let fast = args.iter().any(|a| a == "--fast");
    let frames: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(60);
    let lp = haptic_sim::camera::LLVMPIPE_THREADS_VAR;
    println!(
        "{lp}={}",
        std::env::var(lp).unwrap_or_else(|_| "unset".into())
    );
    println!("{frames} ticks x 3 cameras at {SIZE}x{SIZE} per variant; ms per frame");
    println!(
        "{:<52} {:>7} {:>7} {:>7} {:>7} {:>9}",
        "variant", "total", "update", "draw", "read", "setup ms"
    );

    // MuJoCo's defaults through mujoco-rs's renderer (what camera.rs did before)
    if !fast {
        let spec = scene(RenderSpec::presentation());
        let mut twin = Twin::new(&spec)?;
        let t0 = Instant::now();
        let mut r = MjRenderer::builder()
            .width(SIZE)
            .height(SIZE)
            .build(twin.model())
            .map_err(|e| haptic_sim::SimError::Render(e.to_string()))?;
        let setup = t0.elapsed().as_secs_f64();
        let (mut upd, mut draw) = (0.0, 0.0);
        for k in 0..frames {
            advance(&mut twin, k);
            for c in CAMERAS {
                let id = twin.id(MjtObjBase::mjOBJ_CAMERA, c)?;
                r.set_camera(MjvCamera::new_fixed(id));
                let t = Instant::now();
                r.sync_data(twin.data_mut())
                    .map_err(|e| haptic_sim::SimError::Render(e.to_string()))?;
                let t1 = Instant::now();
                r.render()
                    .map_err(|e| haptic_sim::SimError::Render(e.to_string()))?;
                upd += (t1 - t).as_secs_f64();
                draw += t1.elapsed().as_secs_f64();
            }
        }
        let n = (frames * 3) as f64;
        let both = format!("{:.2}*", 1e3 * draw / n);
        println!(
            "{:<52} {:>7.2} {:>7.2} {both:>7} {:>7} {:>9.1}",
            "before: MjRenderer, 640x480 buffer, 4x MSAA, shadows",
            1e3 * (upd + draw) / n,
            1e3 * upd / n,
            "*",
            1e3 * setup
        );
    }

    let full = RenderSpec::presentation();
    let variants: [(&str, RenderSpec, (u32, u32)); 6] = [
        (
            "rig: 640x480 buffer, 4x MSAA, shadows 2048",
            full,
            (640, 480),
        ),
        (
            "rig: buffer 128x128, 4x MSAA, shadows 2048",
            full,
            (SIZE, SIZE),
        ),
        (
            "rig: buffer 128x128, no MSAA, shadows 2048",
            RenderSpec { samples: 0, ..full },
            (SIZE, SIZE),
        ),
        (
            "rig: buffer 128x128, no MSAA, no shadows",
            RenderSpec {
                samples: 0,
                shadows: false,
                ..full
            },
            (SIZE, SIZE),
        ),
        (
            "rig: ... and 16 slices for round shapes",
            RenderSpec {
                samples: 0,
                shadows: false,
                slices: 16,
                ..full
            },
            (SIZE, SIZE),
        ),
        (
            "rig: ... and 1 quad a box face (the default)",
            RenderSpec::default(),
            (SIZE, SIZE),
        ),
    ];
    // `--fast`: only the variants without shadows (the others take ~50 ms a frame)
    for (label, render, buffer) in variants.into_iter().filter(|v| !(fast && v.1.shadows)) {
        let spec = scene(render);
        let mut twin = Twin::new(&spec)?;
        // a first rig makes the thread's contexts; the second is what an episode pays
        drop(CameraRig::in_buffer(&twin, SIZE, SIZE, buffer)?);
        let mut rig = CameraRig::in_buffer(&twin, SIZE, SIZE, buffer)?;
        for k in 0..frames {
            advance(&mut twin, k);
            for c in CAMERAS {
                rig.render(&mut twin, c)?;
            }
        }
        let t = rig.timing();
        let n = t.frames as f64;
        println!(
            "{:<52} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>9.1}",
            label,
            1e3 * (t.update_s + t.draw_s + t.read_s) / n,
            1e3 * t.update_s / n,
            1e3 * t.draw_s / n,
            1e3 * t.read_s / n,
            1e3 * t.setup_s
        );
    }
    println!("* MjRenderer draws and reads in one call: the 'draw' column holds both");
    Ok(())
}
