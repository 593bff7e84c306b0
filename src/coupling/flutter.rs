//! Time-domain flutter analysis as Section VI.A of the paper does it: at each airspeed the wing is
//! started from its static equilibrium with a small perturbation and marched in time; the growth
//! rate of the response tells damped from growing, and the onset is interpolated where the growth
//! rate changes sign.
//!
//! The growth rate σ is the least-squares slope of ln(amplitude) against time, the amplitude being
//! half the rise or fall between successive extrema of the response (mean and linear trend
//! removed) after an initial transient, so the least-damped mode dominates, down to a noise floor
//! of 1e-4 of the largest amplitude (a well-damped response sinks into round-off); the
//! frequency is π over the mean spacing of successive extrema.

/// Growth rate and frequency of one response history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Growth {
    /// σ of a response ~ e^{σt}, 1/s (positive: growing).
    pub growth_rate_1_s: f64,
    /// Circular frequency of the oscillation, rad/s.
    pub frequency_rad_s: f64,
    /// Extrema used in the fit.
    pub peaks: usize,
}

/// Fits σ and ω to `signal(t)` sampled at `dt_s`, skipping the first `discard_s`.
/// Returns `None` when fewer than three extrema remain.
pub fn growth_rate(signal: &[f64], dt_s: f64, discard_s: f64) -> Option<Growth> {
    let start = ((discard_s / dt_s).ceil() as usize).min(signal.len());
    let s = &signal[start..];
    if s.len() < 5 {
        return None;
    }
    // Remove the mean (the static deflection) over the window, then a linear trend, which is a
    // slowly drifting static part.
    let n = s.len() as f64;
    let mean_t = (n - 1.0) / 2.0;
    let mean = s.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, y) in s.iter().enumerate() {
        let x = i as f64 - mean_t;
        sxy += x * (y - mean);
        sxx += x * x;
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let detrended = |i: usize| s[i] - mean - slope * (i as f64 - mean_t);

    // Extrema by parabolic interpolation of the three samples around each sign change of the
    // slope: sub-sample peak times and amplitudes.
    let mut ext_t = Vec::new();
    let mut ext_v = Vec::new();
    for i in 1..s.len() - 1 {
        let (a, b, c) = (detrended(i - 1), detrended(i), detrended(i + 1));
        let is_max = b > a && b >= c;
        let is_min = b < a && b <= c;
        if !(is_max || is_min) {
            continue;
        }
        let denom = a - 2.0 * b + c;
        let (offset, value) = if denom.abs() > 0.0 {
            let d = 0.5 * (a - c) / denom;
            (d, b - 0.25 * (a - c) * d)
        } else {
            (0.0, b)
        };
        ext_t.push((start + i) as f64 * dt_s + offset * dt_s);
        ext_v.push(value);
    }
    // Amplitude from half the rise or fall between successive extrema, which cancels whatever
    // offset the mean removal left.
    // A well-damped response sinks into round-off within the window: only amplitudes above
    // NOISE_FLOOR of the largest one count, and the fit stops at the first that is not.
    const NOISE_FLOOR: f64 = 1e-4;
    let largest = (1..ext_t.len())
        .map(|k| 0.5 * (ext_v[k] - ext_v[k - 1]).abs())
        .fold(0.0, f64::max);
    let mut times = Vec::new();
    let mut logs = Vec::new();
    for k in 1..ext_t.len() {
        let amplitude = 0.5 * (ext_v[k] - ext_v[k - 1]).abs();
        // (NaN amplitudes stop the fit too.)
        if amplitude.is_nan() || amplitude <= NOISE_FLOOR * largest {
            break;
        }
        times.push(0.5 * (ext_t[k] + ext_t[k - 1]));
        logs.push(amplitude.ln());
    }
    if times.len() < 3 {
        return None;
    }
    let m = times.len() as f64;
    let tm = times.iter().sum::<f64>() / m;
    let lm = logs.iter().sum::<f64>() / m;
    let (mut num, mut den) = (0.0, 0.0);
    for (t, l) in times.iter().zip(&logs) {
        num += (t - tm) * (l - lm);
        den += (t - tm) * (t - tm);
    }
    let sigma = num / den;
    let spacing = (times[times.len() - 1] - times[0]) / (m - 1.0);
    Some(Growth {
        growth_rate_1_s: sigma,
        frequency_rad_s: std::f64::consts::PI / spacing,
        peaks: times.len(),
    })
}

/// One point of a flutter sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepPoint {
    pub speed_m_s: f64,
    pub growth: Option<Growth>,
}

/// The first change of the growth rate from negative to positive along the sweep (ascending
/// speeds), linearly interpolated: `(speed, frequency)`.
pub fn onset(sweep: &[SweepPoint]) -> Option<(f64, f64)> {
    for w in sweep.windows(2) {
        let (Some(g0), Some(g1)) = (w[0].growth, w[1].growth) else {
            continue;
        };
        let (s0, s1) = (g0.growth_rate_1_s, g1.growth_rate_1_s);
        if s0 < 0.0 && s1 >= 0.0 {
            let f = -s0 / (s1 - s0);
            let speed = w[0].speed_m_s + f * (w[1].speed_m_s - w[0].speed_m_s);
            let freq = g0.frequency_rad_s + f * (g1.frequency_rad_s - g0.frequency_rad_s);
            return Some((speed, freq));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn damped(sigma: f64, omega: f64, dt: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                0.3 + 0.01 * t + 1e-3 * (sigma * t).exp() * (omega * t + 0.4).sin()
            })
            .collect()
    }

    #[test]
    fn recovers_growth_and_frequency_of_a_synthetic_response() {
        for &(sigma, omega) in &[(-1.5, 69.0), (0.8, 22.4), (0.0, 5.0)] {
            let g = growth_rate(&damped(sigma, omega, 2e-3, 2000), 2e-3, 0.5).unwrap();
            assert!((g.growth_rate_1_s - sigma).abs() < 0.05, "{g:?} vs {sigma}");
            assert!(
                (g.frequency_rad_s - omega).abs() / omega < 0.01,
                "{g:?} vs {omega}"
            );
        }
    }

    #[test]
    fn onset_interpolates_the_sign_change() {
        let mk = |speed, sigma, freq| SweepPoint {
            speed_m_s: speed,
            growth: Some(Growth {
                growth_rate_1_s: sigma,
                frequency_rad_s: freq,
                peaks: 10,
            }),
        };
        let sweep = [
            mk(150.0, -2.0, 70.0),
            mk(160.0, -1.0, 69.0),
            mk(170.0, 1.0, 67.0),
        ];
        let (v, w) = onset(&sweep).unwrap();
        assert!((v - 165.0).abs() < 1e-12);
        assert!((w - 68.0).abs() < 1e-12);
        assert!(onset(&sweep[..2]).is_none());
    }
}
