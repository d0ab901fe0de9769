//! What the bus allocates in steady state, which decides what a real-time thread may call.
//!
//! Receiving allocates nothing, so the servo thread may take chunks from the bus. Publishing does
//! allocate: iceoryx2 0.10 creates a small reference-counted state for every loaned sample
//! (`ChunkMutSharedState`), one heap allocation per send. A real-time thread must therefore hand
//! what it publishes to a normal thread (an rtrb ring) instead of calling `send` itself. The
//! second test pins that count, so an iceoryx2 upgrade that removes the allocation is noticed.

use flowrt_runtime::alloc::{CountingAllocator, count_allocations};
use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{ActionChunk, RobotState, topic};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

fn bus(test: &str) -> Bus {
    Bus::builder()
        .namespace(&format!("t{}_{test}", std::process::id()))
        .create()
        .unwrap()
}

#[test]
fn receiving_allocates_nothing() {
    let bus = bus("alloc_rx");
    let publisher = bus
        .publisher::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let subscriber = bus
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let mut received = 0;
    for round in 0..200u64 {
        for id in 0..4 {
            publisher
                .send(ActionChunk {
                    chunk_id: round * 4 + id,
                    ..Default::default()
                })
                .unwrap();
        }
        let (n, got) = count_allocations(|| {
            let mut got = 0;
            while let Some(chunk) = subscriber.receive().unwrap() {
                got += usize::from(chunk.chunk_id >= round * 4);
            }
            got
        });
        assert_eq!(n, 0, "receive allocated in round {round}");
        received += got;
    }
    assert_eq!(received, 800);
}

#[test]
fn publishing_allocates_once_per_sample_in_iceoryx2_0_10() {
    let bus = bus("alloc_tx");
    let publisher = bus
        .publisher::<RobotState>(topic::ROBOT_STATE)
        .create()
        .unwrap();
    let subscriber = bus
        .subscriber::<RobotState>(topic::ROBOT_STATE)
        .create()
        .unwrap();
    for _ in 0..100 {
        publisher.send(RobotState::default()).unwrap();
        while subscriber.receive().unwrap().is_some() {}
    }
    let (n, _) = count_allocations(|| {
        for _ in 0..1000 {
            publisher.send(RobotState::default()).unwrap();
        }
    });
    assert_eq!(
        n, 1000,
        "iceoryx2's per-loan allocation changed: revisit who may publish from a real-time thread"
    );
}
