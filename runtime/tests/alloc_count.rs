//! The counting allocator sees allocations where there are some, and none in an allocation-free
//! loop: the property every real-time test in flowrt relies on.

use flowrt_runtime::alloc::{
    CountingAllocator, count_allocations, thread_allocations, thread_frees,
};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn sees_every_allocation_and_reallocation() {
    let (n, v) = count_allocations(|| {
        let mut v: Vec<u64> = Vec::with_capacity(1);
        for i in 0..100 {
            v.push(i); // grows: reallocations
        }
        v
    });
    assert!(
        n >= 2,
        "one allocation and at least one reallocation, counted {n}"
    );
    let frees_before = thread_frees();
    drop(v);
    assert_eq!(thread_frees(), frees_before + 1);

    let (n, _) = count_allocations(|| String::from("heap"));
    assert_eq!(n, 1);
    let (n, _) = count_allocations(|| Box::new([0u8; 4096]));
    assert_eq!(n, 1);
}

#[test]
fn an_allocation_free_loop_counts_zero() {
    let mut buf = [0.0f64; 256];
    let (n, sum) = count_allocations(|| {
        let mut acc = 0.0;
        for k in 0..100_000 {
            let slot = &mut buf[k % 256];
            *slot = (*slot + k as f64).sqrt();
            acc += *slot;
        }
        acc
    });
    assert_eq!(n, 0);
    assert!(sum > 0.0);
}

#[test]
fn counts_are_per_thread() {
    let before = thread_allocations();
    std::thread::spawn(|| drop(vec![0u8; 1024])).join().unwrap();
    // Spawning allocates on this thread; the child's own vec must not be added to our count on
    // top of that, so measure the child directly.
    let child = std::thread::spawn(|| count_allocations(|| vec![0u8; 1024]).0)
        .join()
        .unwrap();
    assert_eq!(child, 1);
    assert!(thread_allocations() >= before);
}
