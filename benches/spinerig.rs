//! Criterion benchmarks (`cargo bench --bench spinerig`); results and how to reproduce them are in
//! BENCHMARKS.md. Each group carries its own baseline, run in the same command.

use std::hint::black_box;
use std::path::Path;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use spinerig::asset::{Asset, Body, BodyKind};
use spinerig::bend::{BendParams, Extensions, bend};
use spinerig::clip::{self, Clip, Length};
use spinerig::rig::{Angles, Rig};
use spinerig::torso::SkinMode;

fn bend_one(c: &mut Criterion) {
    let rig = Rig::builtin("male-95").unwrap();
    let rest = rig.rest_pose();
    let mut group = c.benchmark_group("bend");
    // Baseline: summing the pose (the least any bend must do).
    group.bench_function("baseline_sums_18", |b| b.iter(|| spinerig::pose::sums(black_box(&rest))));
    let fig1 = BendParams::new(rig.len(), Angles::new(-52.0, 58.0, -7.0));
    group.bench_function("figure1_18_joints_3_dof", |b| b.iter(|| bend(&rig, black_box(&rest), black_box(&fig1)).unwrap()));
    let mut resisted = BendParams::new(rig.len(), Angles::new(30.0, 70.0, 40.0));
    resisted.initiator = Some(3);
    resisted.resistor = Some(10);
    resisted.resistance = 1.0;
    group.bench_function("resisted_saturating_18_joints_3_dof", |b| b.iter(|| bend(&rig, black_box(&rest), black_box(&resisted)).unwrap()));
    // The Figure 1 target with coupling and posture-dependent limits on: the cost of the extensions.
    let mut coupled = fig1.clone();
    coupled.ext = Extensions { coupling: true, coupled_limits: true, free_axial: false };
    group.bench_function("figure1_coupled_18_joints_3_dof", |b| b.iter(|| bend(&rig, black_box(&rest), black_box(&coupled)).unwrap()));
    group.finish();
}

fn cervical() -> Rig {
    Rig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/cervical-25.json")).unwrap()
}

fn bake_breathing(rig: &Rig, fps: u32, seconds: f64) -> spinerig::asset::Animation {
    let clip = Clip::builtin("breathing").unwrap();
    clip::bake(rig, &clip, fps, Length::Duration(seconds), &mut |_, _| {}).unwrap()
}

fn bake(c: &mut Criterion) {
    let rig = Rig::default_rig();
    let mut group = c.benchmark_group("bake");
    group.sample_size(20);
    // 60 s at 60 fps = 3601 keys, solved and converted to quaternions, nothing written.
    group.throughput(Throughput::Elements(3601));
    group.bench_function("breathing_60s_60fps_18_joints", |b| b.iter(|| bake_breathing(&rig, 60, 60.0)));
    group.finish();

    // Cost growth: against frames (1k, 10k, 100k keys) and against joints (18 vs the 25-joint cervical rig).
    let mut group = c.benchmark_group("growth");
    group.sample_size(10);
    let cerv = cervical();
    for frames in [1_000u64, 10_000, 100_000] {
        let secs = (frames - 1) as f64 / 60.0;
        group.throughput(Throughput::Elements(frames));
        group.bench_with_input(BenchmarkId::new("frames_18_joints", frames), &secs, |b, &s| b.iter(|| bake_breathing(&rig, 60, s)));
        if frames == 10_000 {
            group.bench_with_input(BenchmarkId::new("frames_25_joints", frames), &secs, |b, &s| b.iter(|| bake_breathing(&cerv, 60, s)));
        }
    }
    group.finish();
}

fn write(c: &mut Criterion) {
    // A 10-minute clip at 60 fps written as .glb, next to a plain copy of a file of the same size.
    let rig = Rig::default_rig();
    let mut asset = Asset::posed(rig.clone(), &rig.rest_pose(), SkinMode::Smooth).unwrap();
    asset.animations.push(bake_breathing(&rig, 60, 600.0));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ten-minutes.glb");
    spinerig::export::write_file(&out, &asset).unwrap();
    let size = std::fs::metadata(&out).unwrap().len();
    let src = dir.path().join("same-size.bin");
    std::fs::write(&src, vec![0x5au8; size as usize]).unwrap();
    let copy = dir.path().join("copy.bin");
    let mut group = c.benchmark_group("write");
    group.sample_size(10);
    group.throughput(Throughput::Bytes(size));
    group.bench_function("baseline_copy_same_size", |b| b.iter(|| std::fs::copy(&src, &copy).unwrap()));
    group.bench_function("glb_10min_60fps", |b| b.iter(|| spinerig::export::write_file(&out, black_box(&asset)).unwrap()));
    group.finish();
}

/// The figure's cost per asset: the fit alone, the fitted and bound body, and the whole body with its
/// corrective and breathing morphs, and the torso cut from it, against the parametric torso's body as
/// a baseline.
fn body(c: &mut Criterion) {
    let rig = Rig::default_rig();
    let mut group = c.benchmark_group("body");
    group.sample_size(10);
    group.bench_function("baseline_torso_smooth", |b| b.iter(|| Body::build(black_box(&rig), SkinMode::Smooth, BodyKind::Torso).unwrap()));
    group.bench_function("figure_fit", |b| b.iter(|| spinerig::body::Figure::build(black_box(&rig))));
    group.bench_function("figure_bound_slices", |b| b.iter(|| Body::build(black_box(&rig), SkinMode::Slices, BodyKind::Figure).unwrap()));
    group.bench_function("figure_smooth_with_morphs", |b| b.iter(|| Body::build(black_box(&rig), SkinMode::Smooth, BodyKind::Figure).unwrap()));
    group.bench_function("torso_cut_smooth_with_morphs", |b| b.iter(|| Body::build(black_box(&rig), SkinMode::Smooth, BodyKind::TorsoCut).unwrap()));
    group.finish();
}

/// A scaled sample of the 1 000-asset batch of `scripts/bench.sh` (adult-average breathing assets at
/// statures evenly spaced from 1.45 to 1.95 m, each a different body, written as .glb): 20 of its
/// statures, the default figure, against the same 20 assets on the parametric torso as the baseline.
/// Times ×50 estimate the whole batch on the same cores.
fn batch(c: &mut Criterion) {
    batch_group(c, "batch");
}

/// The groups of [`batch`] under any measurement.
fn batch_group<M: criterion::measurement::Measurement>(c: &mut Criterion<M>, name: &str) {
    use spinerig::batch::{Manifest, run_all};
    let manifest: Manifest =
        serde_json::from_str(r#"{"rigs": ["adult-average"], "statures": {"from": 1.45, "to": 1.95, "count": 20}, "clips": ["breathing"], "formats": ["glb"]}"#)
            .unwrap();
    let jobs = manifest.jobs("bench").unwrap();
    let figure = manifest.settings("bench").unwrap();
    let torso = spinerig::batch::Settings { body: BodyKind::Torso, ..figure };
    let dir = tempfile::tempdir().unwrap();
    let mut group = c.benchmark_group(name);
    group.sample_size(10);
    group.throughput(Throughput::Elements(jobs.len() as u64));
    let run = |settings: &spinerig::batch::Settings| {
        let results = run_all(&jobs, settings, dir.path(), &|_| {});
        assert!(results.iter().all(|r| r.outcome.is_ok()));
    };
    group.bench_function("baseline_torso_20_statures", |b| b.iter(|| run(&torso)));
    group.bench_function("figure_20_statures", |b| b.iter(|| run(&figure)));
    group.finish();
}

/// Criterion's measurement of the process's CPU time (all threads, user and system), nanoseconds:
/// on a machine shared with other work, wall time mostly measures the others' load.
struct CpuTime;

fn cpu_now() -> u64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid timespec for clock_gettime to write.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

impl criterion::measurement::Measurement for CpuTime {
    type Intermediate = u64;
    type Value = std::time::Duration;
    fn start(&self) -> u64 {
        cpu_now()
    }
    fn end(&self, start: u64) -> std::time::Duration {
        std::time::Duration::from_nanos(cpu_now() - start)
    }
    fn add(&self, a: &std::time::Duration, b: &std::time::Duration) -> std::time::Duration {
        *a + *b
    }
    fn zero(&self) -> std::time::Duration {
        std::time::Duration::ZERO
    }
    fn to_f64(&self, v: &std::time::Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn criterion::measurement::ValueFormatter {
        &CpuFormatter
    }
}

/// Shows CPU nanoseconds in seconds or milliseconds.
struct CpuFormatter;

impl criterion::measurement::ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical >= 1e9 { (1e9, "s (CPU)") } else { (1e6, "ms (CPU)") };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, throughput: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match throughput {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => *n as f64,
            _ => 1.0,
        };
        values.iter_mut().for_each(|v| *v = n * 1e9 / *v);
        "elem/s (CPU)"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

/// [`batch`] measured in CPU time (`batch_cpu/*`).
fn batch_cpu(c: &mut Criterion<CpuTime>) {
    batch_group(c, "batch_cpu");
}

criterion_group!(benches, bend_one, bake, write, body, batch);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(CpuTime);
    targets = batch_cpu
}
criterion_main!(benches, cpu);
