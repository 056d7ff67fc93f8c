//! Fixed workloads of the camera bench for instruction counts (`valgrind --tool=callgrind`),
//! which unlike wall times are not disturbed by other load on the machine:
//! `camera_count frame N` processes N tracked frames with two neighbours in view (after an 8 s
//! warm-up that decodes both IDs), `camera_count formation S` flies S simulated seconds of the
//! bench's 4-UAV camera square (after 10 s). Compare the counts of the measured phase by running
//! with N (or S) and 0 and subtracting.

use formation_bench::{camera_square, tracked_camera};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(String::as_str).unwrap_or("frame");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    match what {
        "frame" => {
            let mut tracked = tracked_camera();
            let mut calls = 0u64;
            for _ in 0..n {
                tracked.next_frame();
                calls += tracked.cam.last_p3p_calls(0) as u64;
            }
            println!("{n} frames, {calls} P3P solves");
        }
        _ => {
            let mut sim = camera_square();
            let t0 = std::time::Instant::now();
            for _ in 0..40 * n {
                sim.step().unwrap();
            }
            let wall = t0.elapsed().as_secs_f64();
            if n > 0 {
                println!(
                    "{n} simulated s in {wall:.3} s wall: {:.0}x real time",
                    n as f64 / wall
                );
            }
        }
    }
}
