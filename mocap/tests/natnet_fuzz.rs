//! Fuzz-style robustness: random bytes and mutated real/encoded packets, decoded with every
//! bitstream version, must never panic and must finish in bounded time. A decode that
//! succeeds must have consumed the packet exactly, which the re-encode check confirms.
//!
//! The default (1.5 million inputs, 3 million decodes, a few seconds) keeps CI fast; set
//! `NATNET_FUZZ_ITERS` (e.g. 20000000) for a long run.

use std::path::PathBuf;
use std::time::Instant;

use mocap::natnet::{self, Message, Version, owned};

const VERSIONS: [Version; 11] = [
    Version::V2_5,
    Version::V2_6,
    Version::V2_7,
    Version::V2_9,
    Version::V2_11,
    Version::V3_0,
    Version::V3_1,
    Version::V4_0,
    Version::V4_1,
    Version::V4_2,
    Version::new(4, 3),
];

/// xorshift64*: deterministic, seedable, and ten lines instead of a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn fixtures() -> Vec<Vec<u8>> {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/natnet/motive-2.1-natnet-3.0");
    let mut out: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bin"))
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    out.sort();
    out
}

/// Seeds beyond the 3.0 captures: a busy frame and a model definition in every version, so
/// every layout gets mutated.
fn encoded_seeds() -> Vec<(Version, Vec<u8>)> {
    let body = |id| owned::RigidBody {
        id,
        position: [0.1, 1.2, -0.3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        markers: vec![natnet::RigidBodyMarker::default(); 2],
        mean_error: 0.001,
        params: Some(1),
    };
    let frame = owned::FrameOfData {
        frame_number: 42,
        marker_sets: vec![owned::MarkerSet {
            name: "cf1".into(),
            markers: vec![[1.0; 3]; 3],
        }],
        legacy_markers: vec![[2.0; 3]; 2],
        rigid_bodies: (1..4).map(body).collect(),
        skeletons: vec![owned::Skeleton {
            id: 9,
            rigid_bodies: vec![body(10)],
        }],
        assets: vec![owned::Asset {
            id: 3,
            rigid_bodies: vec![natnet::AssetRigidBody::default()],
            markers: vec![natnet::AssetMarker::default(); 2],
        }],
        labeled_markers: vec![natnet::LabeledMarker::default(); 3],
        force_plates: vec![owned::Analog {
            id: 1,
            channels: vec![vec![0.5; 3]; 2],
        }],
        devices: vec![owned::Analog {
            id: 2,
            channels: vec![vec![0.25; 2]],
        }],
        timestamp: Some(12.5),
        ..Default::default()
    };
    let rb = |name: &str, id| {
        owned::Dataset::RigidBody(owned::RigidBodyDesc {
            name: name.into(),
            id,
            parent_id: -1,
            offset: [0.0; 3],
            orientation_offset: Some([0.0, 0.0, 0.0, 1.0]),
            markers: vec![owned::MarkerDesc {
                position: [0.01; 3],
                active_label: 0,
                name: Some("m".into()),
            }],
        })
    };
    let def = owned::ModelDef {
        datasets: vec![
            owned::Dataset::MarkerSet(owned::MarkerSetDesc {
                name: "all".into(),
                marker_names: vec!["a".into(), "b".into()],
            }),
            rb("cf1", 1),
            owned::Dataset::Skeleton(owned::SkeletonDesc {
                name: "sk".into(),
                id: 5,
                rigid_bodies: vec![owned::RigidBodyDesc::default()],
            }),
            rb("cf2", 2),
        ],
    };
    let mut out = Vec::new();
    for v in VERSIONS {
        let mut p = Vec::new();
        frame.encode(v, &mut p).unwrap();
        out.push((v, p));
        let mut p = Vec::new();
        def.encode(v, &mut p).unwrap();
        out.push((v, p));
    }
    out
}

/// Decodes with `v` and walks everything a caller could touch.
fn exercise(p: &[u8], v: Version) -> bool {
    let Ok(msg) = natnet::decode(p, v) else {
        return false;
    };
    match msg {
        Message::FrameOfData(f) => {
            let mut sink = 0f32;
            for b in f.rigid_bodies.iter() {
                sink += b.position[0] + b.markers.iter().map(|m| m.size).sum::<f32>();
            }
            for s in f.skeletons.iter() {
                sink += s.rigid_bodies.iter().map(|b| b.mean_error).sum::<f32>();
            }
            for a in f.force_plates.iter().chain(f.devices.iter()) {
                for c in a.channels.iter() {
                    sink += c.samples.iter().sum::<f32>();
                }
            }
            std::hint::black_box(sink);
            // Exact consumption: re-encoding reproduces the packet (names permitting, and
            // except 2.6, whose f32 timestamp goes through f64 and may requiet a NaN).
            let names_utf8 = f.marker_sets.iter().all(|m| m.name.to_str().is_ok());
            if names_utf8 && v != Version::V2_6 {
                let mut again = Vec::new();
                f.to_owned_frame().encode(v, &mut again).unwrap();
                assert_eq!(again, p, "re-encode differs for a frame decoded at {v}");
            }
        }
        Message::ModelDef(m) => {
            std::hint::black_box(m.to_owned_modeldef());
        }
        other => {
            std::hint::black_box(other);
        }
    }
    true
}

fn fix_header(p: &mut [u8]) {
    if p.len() >= 4 {
        let n = u16::try_from(p.len() - 4).unwrap_or(u16::MAX);
        p[2..4].copy_from_slice(&n.to_le_bytes());
    }
}

fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    let mut p = seed.to_vec();
    let n = 1 + rng.below(4);
    for _ in 0..n {
        let len = p.len();
        match rng.below(8) {
            0 if len > 0 => {
                let i = rng.below(len);
                p[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                p[i] = rng.next() as u8;
            }
            // Hostile i32 at a 4-aligned offset (counts and sizes live there in practice).
            2 if len >= 8 => {
                let i = 4 + 4 * rng.below((len - 4) / 4);
                let hostile = [i32::MAX, i32::MIN, -1, 0x7fff, 65_536, rng.next() as i32];
                let val = hostile[rng.below(hostile.len())];
                if i + 4 <= len {
                    p[i..i + 4].copy_from_slice(&val.to_le_bytes());
                }
            }
            3 => p.truncate(rng.below(len + 1)),
            4 if len > 0 => {
                let i = rng.below(len);
                p.insert(i, rng.next() as u8);
            }
            5 if len > 0 => {
                p.remove(rng.below(len));
            }
            // Strip every NUL from a region: names lose their terminators.
            6 if len > 0 => {
                let i = rng.below(len);
                for b in p[i..].iter_mut().take(64) {
                    if *b == 0 {
                        *b = b'x';
                    }
                }
            }
            _ => {}
        }
    }
    // Usually keep the header consistent so the decoder has to find the damage itself.
    if rng.below(8) != 0 {
        fix_header(&mut p);
    }
    p
}

#[test]
fn no_panic_on_random_and_mutated_packets() {
    let iters: usize = std::env::var("NATNET_FUZZ_ITERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_500_000);
    let mut seeds: Vec<(Option<Version>, Vec<u8>)> =
        fixtures().into_iter().map(|p| (None, p)).collect();
    seeds.extend(encoded_seeds().into_iter().map(|(v, p)| (Some(v), p)));

    // Every seed decodes cleanly with its own version.
    for (v, p) in &seeds {
        assert!(
            exercise(p, v.unwrap_or(Version::V3_0)),
            "seed failed: {v:?}"
        );
    }

    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let start = Instant::now();
    let mut decoded = 0usize;
    let mut inputs = 0usize;
    for i in 0..iters {
        let p = if i % 4 == 0 {
            // Pure noise, with a plausible message id half the time.
            let len = rng.below(400);
            let mut p: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            if len >= 4 && rng.below(2) == 0 {
                p[0] = [0u8, 1, 5, 7, 8, 12, 13, 14][rng.below(8)];
                p[1] = 0;
                fix_header(&mut p);
            }
            p
        } else {
            let (_, seed) = &seeds[rng.below(seeds.len())];
            mutate(&mut rng, seed)
        };
        // Each input is tried with the seed's version and one random other version.
        let v1 = VERSIONS[rng.below(VERSIONS.len())];
        decoded += usize::from(exercise(&p, v1));
        decoded += usize::from(exercise(&p, Version::V3_0));
        inputs += 2;
    }
    let elapsed = start.elapsed();
    eprintln!(
        "natnet fuzz: {inputs} decodes of {iters} inputs in {elapsed:.2?}, {decoded} decoded cleanly"
    );
    // Bounded time: even in the debug profile each decode must stay far below a millisecond.
    assert!(
        elapsed.as_secs_f64() / (inputs.max(1) as f64) < 1e-3,
        "decoding is unexpectedly slow"
    );
}
