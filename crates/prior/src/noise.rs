//! Corrupting a clean part indicator for training, as the paper or the authors' code does.
use coseg_geometry::SeededRng;

use crate::Noise;

/// The noisy indicator the prior sees for a clean part `clean` (one bool per point).
///
/// - `Flip`: a fraction f ∈ [min, max] of the part's size is flipped, half by dropping
///   foreground points and half by adding background points (over- and under-segmentation,
///   as a K-way classifier's proposals have).
/// - `Jitter`: the authors' soft mask `gt − u·gt − v·(gt − 1)`, u, v ∈ [0, max).
pub fn corrupt(clean: &[bool], noise: &Noise, rng: &mut SeededRng) -> Vec<f32> {
    match *noise {
        Noise::Jitter { max } => clean
            .iter()
            .map(|&c| {
                let (u, v) = (rng.range_f64(0.0, max), rng.range_f64(0.0, max));
                let g = if c { 1.0 } else { 0.0 };
                (g - u * g - v * (g - 1.0)) as f32
            })
            .collect(),
        Noise::Flip { min, max } => {
            let mut out: Vec<f32> = clean.iter().map(|&c| if c { 1.0 } else { 0.0 }).collect();
            let mut fg: Vec<usize> = (0..clean.len()).filter(|&i| clean[i]).collect();
            let mut bg: Vec<usize> = (0..clean.len()).filter(|&i| !clean[i]).collect();
            let flips = (rng.range_f64(min, max) * fg.len() as f64).round() as usize;
            rng.shuffle(&mut fg);
            rng.shuffle(&mut bg);
            let out_count = (flips / 2).min(fg.len());
            for &i in fg.iter().take(out_count) {
                out[i] = 0.0;
            }
            for &i in bg.iter().take(flips - out_count) {
                out[i] = 1.0;
            }
            out
        }
    }
}

/// Intersection over union of a predicted and a clean part.
pub fn iou(predicted: &[bool], clean: &[bool]) -> f64 {
    let inter = predicted.iter().zip(clean).filter(|(p, c)| **p && **c).count();
    let union = predicted.iter().zip(clean).filter(|(p, c)| **p || **c).count();
    if union == 0 { 1.0 } else { inter as f64 / union as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flip_noise_flips_the_requested_fraction() {
        let clean: Vec<bool> = (0..1000).map(|i| i < 400).collect();
        let noisy = corrupt(&clean, &Noise::Flip { min: 0.25, max: 0.25 }, &mut SeededRng::new(1));
        let flipped = noisy.iter().zip(&clean).filter(|(n, c)| (**n > 0.5) != **c).count();
        assert_eq!(flipped, 100);
        let as_bool: Vec<bool> = noisy.iter().map(|&x| x > 0.5).collect();
        assert!((iou(&as_bool, &clean) - 350.0 / 450.0).abs() < 1e-9);
    }

    #[test]
    fn jitter_stays_within_its_bound() {
        let clean: Vec<bool> = (0..100).map(|i| i % 2 == 0).collect();
        let noisy = corrupt(&clean, &Noise::Jitter { max: 0.05 }, &mut SeededRng::new(2));
        for (n, c) in noisy.iter().zip(&clean) {
            assert!(if *c { *n > 0.94 && *n <= 1.0 } else { *n >= 0.0 && *n < 0.06 });
        }
    }
}
