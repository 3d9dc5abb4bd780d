//! The decoder borrows from the packet: decoding a frame and walking all of it allocates
//! nothing. Checked with a counting global allocator (its own test binary, so nothing else
//! runs on this thread's counter).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mocap::natnet::{self, Message, Version, owned};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator unchanged; only counts calls on this thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn decoding_a_frame_allocates_nothing() {
    let body = |id| owned::RigidBody {
        id,
        position: [0.1, 1.2, -0.3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        markers: vec![natnet::RigidBodyMarker::default(); 3],
        mean_error: 0.001,
        params: Some(1),
    };
    let frame = owned::FrameOfData {
        marker_sets: vec![owned::MarkerSet {
            name: "cf1".into(),
            markers: vec![[1.0; 3]; 4],
        }],
        rigid_bodies: (1..=50).map(body).collect(),
        skeletons: vec![owned::Skeleton {
            id: 1,
            rigid_bodies: vec![body(99)],
        }],
        labeled_markers: vec![natnet::LabeledMarker::default(); 20],
        devices: vec![owned::Analog {
            id: 2,
            channels: vec![vec![0.5; 4]; 2],
        }],
        ..Default::default()
    };
    for v in [Version::V2_5, Version::V2_9, Version::V3_0, Version::V4_1] {
        let mut packet = Vec::new();
        frame.encode(v, &mut packet).unwrap();

        let before = allocations();
        let Ok(Message::FrameOfData(f)) = natnet::decode(&packet, v) else {
            panic!("decode failed at {v}")
        };
        let mut sum = 0f32;
        for m in f.marker_sets.iter() {
            sum += m.name.len() as f32 + m.markers.iter().map(|p| p[0]).sum::<f32>();
        }
        for b in f.rigid_bodies.iter() {
            sum += b.position[1] + b.markers.iter().map(|m| m.size).sum::<f32>();
        }
        for s in f.skeletons.iter() {
            sum += s.rigid_bodies.iter().map(|b| b.mean_error).sum::<f32>();
        }
        sum += f.labeled_markers.iter().map(|m| m.size).sum::<f32>();
        for d in f.devices.iter() {
            for c in d.channels.iter() {
                sum += c.samples.iter().sum::<f32>();
            }
        }
        let after = allocations();
        assert!(sum.is_finite());
        assert_eq!(after - before, 0, "decoding a {v} frame allocated");
        assert_eq!(f.rigid_bodies.len(), 50);
    }
}

/// Sanity check that the counter counts: the owned copy does allocate.
#[test]
fn the_counter_sees_allocations() {
    let mut packet = Vec::new();
    owned::FrameOfData {
        rigid_bodies: vec![owned::RigidBody::default(); 3],
        ..Default::default()
    }
    .encode(Version::V3_0, &mut packet)
    .unwrap();
    let f = natnet::FrameOfData::decode(&packet, Version::V3_0).unwrap();
    let before = allocations();
    let owned = f.to_owned_frame();
    assert!(allocations() > before);
    assert_eq!(owned.rigid_bodies.len(), 3);
}
