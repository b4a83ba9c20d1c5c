//! Physics step cost: a settled scene restored from a snapshot before every iteration,
//! inputs from a fixed seed (as MuJoCo's step benchmark does).

use criterion::{criterion_group, criterion_main, Criterion};
use pushgrasp::config::Config;
use pushgrasp::rng::Seeds;
use pushgrasp::sim::{scene, ShapeSet, World};
use std::time::{Duration, Instant};

fn step_scene(c: &mut Criterion) {
    let cfg = Config::default();
    for n in [10usize, 30] {
        let mut world = World::new(&cfg.sim).expect("world");
        let drops = scene::plan_drops(ShapeSet::Train, n, &Seeds::new(7), &cfg).expect("plan");
        // Freshly dropped, not settled: the contact-rich phase that dominates scene resets.
        for d in &drops {
            scene::add_drop(&mut world, d, &cfg).expect("drop");
            world.step(20).expect("step");
        }
        let snap = world.snapshot().expect("snapshot");
        c.bench_function(&format!("step_100_ticks_{n}_objects_1khz"), |b| {
            // Restore untimed, then time the steps alone.
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    world.restore(&snap).expect("restore");
                    let t = Instant::now();
                    world.step(100).expect("step");
                    total += t.elapsed();
                }
                total
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = step_scene
}
criterion_main!(benches);
