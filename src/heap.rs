//! How the process keeps its heap between solves.
//!
//! A solve allocates and frees several megabytes at a time (the classification's Gram
//! blocks, the refinement's KKT system). glibc hands a large freed block back to the
//! kernel at once: below it trims the heap's top once more than its trim threshold is
//! free, and it maps the largest blocks with mmap and unmaps them on free. The next solve
//! then takes every page again as a page fault, the kernel zeroing each one: about 2 600
//! faults and a tenth of a 100-part solve's time on the machines here (docs/results.md).
//! A daemon that solves again and again keeps what it freed instead; its peak heap is
//! some tens of megabytes, well inside its memory budget.

/// Free memory the heap keeps at its top before giving it back (bytes).
const TRIM_THRESHOLD: i32 = 64 << 20;
/// Blocks at least this large are mapped on their own (bytes): glibc's upper limit for
/// its own adaptive threshold, which fixing it also turns off.
const MMAP_THRESHOLD: i32 = 32 << 20;

/// Keep freed memory in the process for the next solve (see the module's comment).
/// Returns whether the allocator took the settings: only glibc's does, elsewhere this
/// changes nothing.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets two of the allocator's parameters, under its own lock.
        unsafe {
            libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
                && libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
