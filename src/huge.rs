//! Large arrays backed by transparent huge pages (2 MB), where the OS offers them.
//!
//! Why: the grid walk's time is the wait for its lanes' cell records, and a ray that steps
//! along z on the dense field jumps 111 KB per cell: with 4 KB pages every step is also a TLB
//! miss (the 32 MB of records span 8,192 pages; the second-level TLB holds about 2,000).
//! Linux backs a region with huge pages only where asked (`madvise(MADV_HUGEPAGE)`, in the
//! default "madvise" mode) and only on first touch, so the hint is given between the
//! allocation and the first write. Memory the allocator hands out again (glibc reuses a freed
//! 32 MB block, so a second build of the same scene gets touched pages) is then collapsed into
//! huge pages after the write (`MADV_COLLAPSE`, Linux 6.1). Elsewhere, or where the kernel
//! declines, this is a plain `Vec`.
//!
//! Used for the grid's cell records. Measured, dense field 1M, 2 threads, four alternating
//! rounds, frame medians 159.1/169.6/157.2/156.4 → 163.1/137.2/159.3/144.6 ms (median of the
//! rounds 158 → 152 ms); with every page of the process huge (`transparent_hugepage=always`,
//! an experiment) 157–165 → 134–153 ms. Within the machine's noise, faster in the median.
//! Also used by the BVH build (`bvh::build`) for its primitive references and the finished
//! node pairs, where the gain is fewer page faults (figures there).

use rayon::prelude::*;

/// Arrays smaller than this are not worth a hint (they span few pages).
const MIN_BYTES: usize = 4 << 20;

/// `(0..n).map(f)`, evaluated in parallel into a vector whose pages are advised huge.
pub fn collect<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    let mut v: Vec<T> = Vec::with_capacity(n);
    advise(v.as_mut_ptr().cast::<u8>(), n * size_of::<T>());
    // `collect_into_vec` writes into the reserved capacity (it reserves `n`, which is there).
    (0..n).into_par_iter().map(f).collect_into_vec(&mut v);
    collapse(v.as_mut_ptr().cast::<u8>(), n * size_of::<T>());
    v
}

/// Asks the OS to back the 2 MB pages wholly inside `ptr..ptr + len` with huge pages when they
/// are first touched (for memory the caller has allocated and not yet written).
pub(crate) fn advise(ptr: *mut u8, len: usize) {
    #[cfg(target_os = "linux")]
    madvise_huge_pages(ptr, len, libc::MADV_HUGEPAGE);
    #[cfg(not(target_os = "linux"))]
    let _ = (ptr, len);
}

/// Asks the OS to move the 2 MB pages wholly inside `ptr..ptr + len`, already written, into
/// huge pages now.
fn collapse(ptr: *mut u8, len: usize) {
    // The Linux value (uapi `mman-common.h`); older kernels reject it, which is harmless.
    #[cfg(target_os = "linux")]
    const MADV_COLLAPSE: libc::c_int = 25;
    #[cfg(target_os = "linux")]
    madvise_huge_pages(ptr, len, MADV_COLLAPSE);
    #[cfg(not(target_os = "linux"))]
    let _ = (ptr, len);
}

#[cfg(target_os = "linux")]
fn madvise_huge_pages(ptr: *mut u8, len: usize, advice: libc::c_int) {
    const HUGE: usize = 2 << 20;
    if len < MIN_BYTES {
        return;
    }
    let start = (ptr as usize).next_multiple_of(HUGE);
    let end = (ptr as usize + len) / HUGE * HUGE;
    if end > start {
        // SAFETY: the range lies inside the vector's own allocation; both advices only change
        // how its pages are backed, never their contents. A failure (a kernel without
        // transparent huge pages, or without `MADV_COLLAPSE`) leaves ordinary pages, which is
        // correct too, so the result is ignored.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, advice);
        }
    }
}

#[cfg(test)]
mod tests {
    /// The hint must not change what is collected, below and above the size it applies to.
    #[test]
    fn collects_every_element_in_order() {
        for n in [0, 5, (super::MIN_BYTES / 4) * 3] {
            let v = super::collect(n, |i| i as u32 * 3);
            assert_eq!(v.len(), n);
            assert!(v.iter().enumerate().all(|(i, &x)| x == i as u32 * 3));
        }
    }
}
