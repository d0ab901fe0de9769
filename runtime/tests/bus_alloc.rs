//! What the bus allocates in steady state, which decides what a real-time thread may call.
//!
//! Receiving from connected publishers allocates nothing, but the first receive after a new
//! publisher appeared sets up its connection and allocates (37 times here). Publishing allocates
//! too: iceoryx2 0.10 creates a small reference-counted state for every loaned sample
//! (`ChunkMutSharedState`), one heap allocation per send. A real-time thread must therefore leave
//! both to a normal thread and exchange messages with it through rtrb rings (the servo's bus
//! thread). The last two tests pin that behaviour, so an iceoryx2 upgrade that changes it is
//! noticed.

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

/// The servo's subscriber predates every policy process, and each (re)start of one is a new
/// publisher to it.
#[test]
fn receiving_from_a_publisher_that_came_later_allocates_once_in_iceoryx2_0_10() {
    let bus = bus("alloc_late");
    let subscriber = bus
        .subscriber::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    assert!(subscriber.receive().unwrap().is_none());
    let publisher = bus
        .publisher::<ActionChunk>(topic::ACTIONS)
        .create()
        .unwrap();
    let mut allocations = Vec::new();
    for id in 0..3 {
        publisher
            .send(ActionChunk {
                chunk_id: id,
                ..Default::default()
            })
            .unwrap();
        let (n, got) = count_allocations(|| subscriber.receive().unwrap().map(|c| c.chunk_id));
        assert_eq!(got, Some(id));
        allocations.push(n);
    }
    assert!(
        allocations[0] > 0 && allocations[1..] == [0, 0],
        "iceoryx2's connection set-up on receive changed ({allocations:?}): revisit whether the \
         servo thread may receive itself"
    );
}
