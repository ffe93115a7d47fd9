//! `pmsim compare A B`: two run folders number by number ([`runs`]), or an
//! EXR image against a reference EXR ([`crate::image_error`]).

pub mod runs;

use std::path::PathBuf;

use crate::error::Error;
use crate::{image_error, output};

#[derive(clap::Args)]
pub struct CompareArgs {
    /// A run folder (or its report.json), or an EXR image.
    pub a: PathBuf,
    /// A run folder (or its report.json), or the reference EXR image.
    pub b: PathBuf,
    /// Block side of the image comparison.
    #[arg(long, default_value_t = 8)]
    pub block: u32,
    /// Run folders: print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
    /// Images: write |A - B| per channel to FILE (EXR, or a PNG preview if FILE ends in .png).
    #[arg(long, value_name = "FILE")]
    pub diff_image: Option<PathBuf>,
}

/// Compare two run folders, or two EXR images, and print the comparison.
pub fn compare(args: CompareArgs) -> Result<(), Error> {
    let CompareArgs {
        a,
        b,
        block,
        json,
        diff_image,
    } = args;
    runs::check_comparable(&a)?;
    runs::check_comparable(&b)?;
    match (runs::run_folder(&a), runs::run_folder(&b)) {
        (Some(ra), Some(rb)) => {
            let c = runs::compare(&ra, &rb)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&c).expect("serialises"));
            } else {
                print!("{}", c.to_text());
            }
            Ok(())
        }
        (None, None) => compare_images(a, b, block, diff_image),
        (ra, _) => {
            let (folder, other) = if ra.is_some() { (a, b) } else { (b, a) };
            Err(Error::Output {
                path: other,
                message: format!(
                    "is not a run folder, but {} is: compare takes two run folders or two EXR images",
                    folder.display()
                ),
            })
        }
    }
}

fn compare_images(
    image: PathBuf,
    reference: PathBuf,
    block: u32,
    diff_image: Option<PathBuf>,
) -> Result<(), Error> {
    let (w, h, a) = output::read_exr(&image)?;
    let (rw, rh, b) = output::read_exr(&reference)?;
    if (w, h) != (rw, rh) || block == 0 {
        return Err(Error::Output {
            path: image,
            message: format!("is {w}x{h}, the reference {rw}x{rh} (block {block})"),
        });
    }
    let c = image_error::compare(w, h, &a, &b, block);
    if let Some(path) = diff_image {
        image_error::write_difference_image(&path, w, h, &a, &b)?;
    }
    println!("{}", serde_json::to_string_pretty(&c).expect("serialises"));
    Ok(())
}
