//! `veer calibrate`: the table calibration of the webcam path. Reads image points paired
//! with table points (clicked pixels, or markers of a colour class found in `--image`),
//! fits the image → table homography, prints its reprojection error and saves it as TOML
//! for `veer perceive` (`[camera] calibration = FILE` or `--calibration FILE`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use vision::CalibrationInput;

use crate::CliError;

/// `veer calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The correspondences: a TOML file with `table_z_m` and four or more `[[points]]`,
    /// each `table_m = [x, y]` (m, robot frame) and either `pixel_px = [u, v]` (a clicked
    /// pixel, u right, v down) or `marker = "red"` (the largest blob of that colour class
    /// in --image; classes are the pipeline's defaults or the file's `[[classes]]`).
    points: PathBuf,
    /// The calibration image, for marker points (PNG or JPEG).
    #[arg(long, value_name = "FILE")]
    image: Option<PathBuf>,
    /// Where to save the calibration; default `calibration.toml` beside the points file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Refuse the calibration if its reprojection error (rms) exceeds this (px).
    #[arg(long, default_value_t = 2.0)]
    max_error_px: f64,
}

/// Run `veer calibrate`; bad input exits with code 2.
pub fn run(args: CalibrateArgs) -> Result<(), CliError> {
    let input = CalibrationInput::load(&args.points).map_err(CliError::input)?;
    let image = match &args.image {
        Some(p) => {
            let bytes =
                std::fs::read(p).with_context(|| format!("--image {}", p.display())).map_err(CliError::input)?;
            Some(vision::frame::decode_color(&p.display().to_string(), &bytes).map_err(CliError::input)?)
        }
        None => None,
    };
    let cal = input
        .solve(image.as_ref())
        .with_context(|| format!("calibrating from {}", args.points.display()))
        .map_err(CliError::input)?;
    println!(
        "calibration from {} points: reprojection error {:.3} px rms, {:.3} px max ({:.2} mm rms on the table)",
        cal.points,
        cal.reprojection_rms_px,
        cal.reprojection_max_px,
        cal.table_rms_m * 1e3
    );
    if cal.reprojection_rms_px.is_nan() || cal.reprojection_rms_px > args.max_error_px {
        return Err(CliError::input(anyhow::anyhow!(
            "reprojection error {:.3} px rms exceeds --max-error-px {}: a point is misclicked or mislabelled",
            cal.reprojection_rms_px,
            args.max_error_px
        )));
    }
    let out = args.out.unwrap_or_else(|| args.points.with_file_name("calibration.toml"));
    std::fs::write(&out, cal.to_toml()).with_context(|| format!("writing {}", out.display()))?;
    println!("saved {}", out.display());
    Ok(())
}
