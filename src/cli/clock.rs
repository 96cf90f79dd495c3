//! CPU clocks for the measuring commands. On a shared machine the wall time of a frame
//! grows with whatever else holds the cores; the CPU time its threads used does not (the
//! work of other processes is not counted), so the measures that rank methods read these.

use std::time::Duration;

fn read(clock: libc::clockid_t) -> Option<Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    (rc == 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// CPU time of the calling thread: on one thread what the engine used.
pub fn thread_cpu_time() -> Option<Duration> {
    read(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// CPU time of every thread of the process so far: over a multi-threaded frame, the
/// frame's work on all its threads (and any time a pool's idle workers spend spinning
/// for more work, which is part of what the frame costs).
pub fn process_cpu_time() -> Option<Duration> {
    read(libc::CLOCK_PROCESS_CPUTIME_ID)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clocks_advance_with_work() {
        let (t0, p0) = (thread_cpu_time().unwrap(), process_cpu_time().unwrap());
        let mut x = 1u64;
        for i in 0..20_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
        }
        std::hint::black_box(x);
        let (t1, p1) = (thread_cpu_time().unwrap(), process_cpu_time().unwrap());
        assert!(t1 > t0 && p1 > p0);
        // The process clock counts this thread's work too.
        assert!(p1 - p0 >= (t1 - t0) / 2, "{:?} {:?}", p1 - p0, t1 - t0);
    }
}
