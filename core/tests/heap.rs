//! The retained heap, measured in a process of its own (page faults are counted per process,
//! so no other test may run beside it).
#![cfg(all(target_os = "linux", target_env = "gnu"))]

use gradeflow_core::heap::HeapPolicy;

/// Minor page faults of this process so far (field 10 of /proc/self/stat).
fn minor_faults() -> u64 {
    let stat = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
    let after_name = &stat[stat.rfind(')').expect("a command name") + 2..];
    let field = after_name.split(' ').nth(7).expect("minflt");
    field.parse().expect("a count")
}

/// The page faults of `frames` frames, each allocating, writing and freeing eight 1 MiB
/// buffers, as a node's frame loop does.
fn faults_of_frames(frames: usize) -> u64 {
    let before = minor_faults();
    for f in 0..frames {
        let buffers: Vec<Vec<u8>> = (0..8).map(|_| vec![f as u8 + 1; 1 << 20]).collect();
        std::hint::black_box(&buffers);
    }
    minor_faults() - before
}

#[test]
fn retained_memory_is_not_faulted_in_again_each_frame() {
    let system = faults_of_frames(20);
    HeapPolicy::Retain.apply();
    faults_of_frames(1); // the loop's high-water mark, faulted in once
    let retained = faults_of_frames(20);
    // 8 MiB a frame is 2048 pages of 4 KiB, which the system's heap faults in every frame.
    assert!(system > 20 * 1500, "system: {system} faults in 20 frames");
    assert!(retained < 200, "retained: {retained} faults in 20 frames");
}
