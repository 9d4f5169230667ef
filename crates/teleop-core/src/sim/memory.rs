//! What a run keeps, allocated fallibly: a run too long for memory is an error, not an
//! abort of the process.
//!
//! A column of a long run is a large allocation, and Linux judges each allocation alone
//! (the default overcommit heuristic refuses one larger than RAM and swap, not many
//! smaller ones that add up to more): each of the 64 columns of 10⁸ ticks (0.8 GB) would be
//! granted on a 16 GB machine, and the process killed once it had written them. So
//! [`columns`] first asks for the whole at once, and gives it back, before reserving the
//! columns one by one. Where the kernel grants everything (`vm.overcommit_memory = 1`)
//! or a cgroup's limit is below what it grants, nothing in the process can tell.

/// `cols` empty columns with room for `n` values each, or the bytes they would need
/// when the memory is not available (or the count does not fit in `usize`).
pub fn columns(cols: usize, n: u64) -> Result<Vec<Vec<f64>>, u128> {
    let bytes = (cols as u128)
        .saturating_mul(u128::from(n))
        .saturating_mul(core::mem::size_of::<f64>() as u128);
    let n = usize::try_from(n).map_err(|_| bytes)?;
    let total = n.checked_mul(cols).ok_or(bytes)?;
    let mut probe: Vec<f64> = Vec::new();
    probe.try_reserve_exact(total).map_err(|_| bytes)?;
    drop(probe);
    let mut out = Vec::new();
    out.try_reserve_exact(cols).map_err(|_| bytes)?;
    for _ in 0..cols {
        let mut c = Vec::new();
        c.try_reserve_exact(n).map_err(|_| bytes)?;
        out.push(c);
    }
    Ok(out)
}

/// `bytes` for a person: `"5.3 TB (5280000000000 bytes)"`.
pub fn bytes_text(bytes: u128) -> String {
    let units = ["bytes", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = bytes as f64;
    let mut i = 0;
    while v >= 1000.0 && i + 1 < units.len() {
        v /= 1000.0;
        i += 1;
    }
    if i == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{v:.1} {} ({bytes} bytes)", units[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_are_reserved_or_refused_with_their_size() {
        let c = columns(3, 1000).unwrap();
        assert_eq!(c.len(), 3);
        assert!(c.iter().all(|v| v.is_empty() && v.capacity() >= 1000));
        // 66 columns of 10¹⁰ ticks: 5.28 TB, refused without touching any of it.
        assert_eq!(columns(66, 10_000_000_000), Err(5_280_000_000_000));
        assert_eq!(columns(66, u64::MAX), Err(66 * 8 * u128::from(u64::MAX)));
        assert_eq!(
            bytes_text(5_280_000_000_000),
            "5.3 TB (5280000000000 bytes)"
        );
        assert_eq!(bytes_text(999), "999 bytes");
    }
}
