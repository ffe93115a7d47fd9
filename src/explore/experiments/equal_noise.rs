//! The equal-noise table: the rays a baseline series needs for another
//! series' noise, and what that saves.

use std::path::Path;

use super::metrics::{Metric, Row, value};
use super::spec::Spec;
use crate::error::Error;
use crate::table::Table;

/// `(x, y)` points sorted by `x`, at `at`: linear interpolation between
/// the two points around it, or beyond the ends along the nearest two;
/// with `true` when it extrapolated.
fn interpolate(points: &[(f64, f64)], at: f64) -> (f64, bool) {
    let n = points.len();
    if n == 1 {
        return (points[0].1, at != points[0].0);
    }
    let i = points
        .windows(2)
        .position(|w| at <= w[1].0)
        .unwrap_or(n - 2);
    let ((x0, y0), (x1, y1)) = (points[i], points[i + 1]);
    let outside = at < points[0].0 || at > points[n - 1].0;
    (y0 + (y1 - y0) * (at - x0) / (x1 - x0), outside)
}

/// [rays] The rays at which `baseline` (its `(rays, noise)` points, by
/// rays) reaches `noise`: log-log interpolation between the two points
/// around it; beyond its range, the least-squares power law of all its
/// points (with `true`).
fn rays_for_noise(baseline: &[(f64, f64)], noise: f64) -> (f64, bool) {
    let logs: Vec<(f64, f64)> = baseline.iter().map(|&(r, n)| (n.ln(), r.ln())).collect();
    let target = noise.ln();
    for w in logs.windows(2) {
        let ((n0, r0), (n1, r1)) = (w[0], w[1]);
        if (n1..=n0).contains(&target) || (n0..=n1).contains(&target) {
            let t = if n0 == n1 {
                0.0
            } else {
                (target - n0) / (n1 - n0)
            };
            return ((r0 + t * (r1 - r0)).exp(), false);
        }
    }
    // log noise = a + b log rays, fitted.
    let m = logs.len() as f64;
    let (sr, sn) = logs
        .iter()
        .fold((0.0, 0.0), |(a, b), &(n, r)| (a + r, b + n));
    let (mr, mn) = (sr / m, sn / m);
    let (cov, var) = logs.iter().fold((0.0, 0.0), |(c, v), &(n, r)| {
        (c + (r - mr) * (n - mn), v + (r - mr) * (r - mr))
    });
    let b = cov / var;
    (((target - mn) / b + mr).exp(), true)
}

/// The second table of a noise experiment: for every point of the other
/// series, the rays `baseline` needs for the same noise and the factor of
/// rays and photon-map bytes that saves (`*`: outside the baseline's
/// measured rays, extrapolated).
pub(super) fn equal_noise_table(
    spec: &Spec,
    baseline: &str,
    rows: &[Row],
    reference: &Path,
) -> Result<String, Error> {
    let first = &rows[0];
    let point = |row: &Row| -> Result<(f64, f64, f64, f64), Error> {
        Ok((
            row.x.parse::<f64>().unwrap_or(f64::NAN),
            value(Metric::Noise, row, first, reference)?,
            value(Metric::PhotonDram, row, first, reference)?,
            value(Metric::PhotonDemand, row, first, reference)?,
        ))
    };
    let mut base = Vec::new();
    for row in rows
        .iter()
        .filter(|r| r.series.as_deref() == Some(baseline))
    {
        base.push(point(row)?);
    }
    base.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut md = String::new();
    if base.len() < 2 {
        return Ok(md);
    }
    let noise: Vec<(f64, f64)> = base.iter().map(|p| (p.0, p.1)).collect();
    let dram: Vec<(f64, f64)> = base.iter().map(|p| (p.0, p.2)).collect();
    let demand: Vec<(f64, f64)> = base.iter().map(|p| (p.0, p.3)).collect();
    md += &format!(
        "\nFor the same noise as `{baseline}`: the rays `{baseline}` needs (log-log \
         interpolation between its points; `*`: beyond its measured rays, along its fitted \
         power law) and how many times the rays, the photon-map DRAM bytes and the demand \
         bytes that is of the row's own (its bytes interpolated linearly in rays).\n\n"
    );
    let series = spec.series.as_ref().map_or("series", |a| a.key.as_str());
    let mut table = Table::new([
        series.to_string(),
        spec.x.key.to_string(),
        "noise".into(),
        format!("`{baseline}` rays for the same noise"),
        "rays saved".into(),
        "DRAM bytes saved".into(),
        "demand bytes saved".into(),
    ]);
    for row in rows
        .iter()
        .filter(|r| r.series.as_deref() != Some(baseline))
    {
        let (rays, n, d, q) = point(row)?;
        let (r_b, far) = rays_for_noise(&noise, n);
        let (d_b, far_d) = interpolate(&dram, r_b);
        let (q_b, _) = interpolate(&demand, r_b);
        let mark = if far || far_d { "*" } else { "" };
        table.row([
            row.series.as_deref().unwrap_or("-").to_string(),
            rays.to_string(),
            format!("{n:.4}"),
            format!("{r_b:.0}{mark}"),
            format!("{:.2}x{mark}", r_b / rays),
            format!("{:.2}x{mark}", d_b / d),
            format!("{:.2}x{mark}", q_b / q),
        ]);
    }
    md += &table.markdown();
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On noise that falls as 1/sqrt(rays), the rays for a noise inside
    /// the measured range are found exactly, and beyond it along the
    /// fitted power law, flagged.
    #[test]
    fn rays_for_noise_follows_the_power_law_and_flags_extrapolation() {
        let points: Vec<(f64, f64)> = [8.0, 16.0, 32.0, 64.0, 128.0]
            .iter()
            .map(|&r: &f64| (r, 1.0 / r.sqrt()))
            .collect();
        let (r, far) = rays_for_noise(&points, 1.0 / 50f64.sqrt());
        assert!((r - 50.0).abs() < 1e-6 && !far, "{r}");
        let (r, far) = rays_for_noise(&points, 1.0 / 1000f64.sqrt());
        assert!((r - 1000.0).abs() < 1e-3 && far, "{r}");
        let (r, far) = rays_for_noise(&points, 0.5);
        assert!((r - 4.0).abs() < 1e-6 && far, "{r}");
    }

    #[test]
    fn interpolate_is_linear_inside_and_beyond_the_points() {
        let points = [(8.0, 100.0), (16.0, 180.0), (32.0, 340.0)];
        assert_eq!(interpolate(&points, 12.0), (140.0, false));
        assert_eq!(interpolate(&points, 64.0), (660.0, true));
        assert_eq!(interpolate(&points, 4.0), (60.0, true));
    }
}
