//! The `irfuse` command line. No algorithm lives here: every command calls the library.

mod cli;

fn main() {
    keep_freed_frames();
    std::process::exit(cli::run());
}

/// Frame-sized buffers (a 1920×1536 RGB frame is 9 MB) are allocated and freed for every pair.
/// By default glibc serves blocks that large with mmap and unmaps them on free, so each pair
/// faulted its pages in afresh: about 6,000 page faults and 15% of a batch's time in the kernel
/// (docs/BENCHMARKS.md, "Fourth pass"). Keeping such blocks in the heap and not trimming it
/// reuses the pages; the process's peak memory is that of the largest pairs in flight, as before.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_frames() {
    extern "C" {
        fn mallopt(param: i32, value: i32) -> i32;
    }
    // glibc's <malloc.h>; 32 MiB is the largest mmap threshold it accepts on 64-bit.
    const M_TRIM_THRESHOLD: i32 = -1;
    const M_MMAP_THRESHOLD: i32 = -3;
    // SAFETY: mallopt only sets allocator parameters; it is called before any other thread runs.
    // A refused value (return 0) leaves glibc's default, which is merely slower.
    unsafe {
        mallopt(M_MMAP_THRESHOLD, 32 << 20);
        mallopt(M_TRIM_THRESHOLD, 512 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_frames() {}
