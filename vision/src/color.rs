//! Colour segmentation and blobs: each pixel's hue, saturation and value tested against
//! the obstacle classes' ranges, each class's mask opened (specks of noise removed) and
//! closed (holes filled) with a square of `morphology_px`, then its 8-connected components
//! (imageproc) measured — area, image centroid, bounds and, when a homography to the table
//! is given, the centroid and area on the table plane (each pixel mapped through the
//! homography and weighted by its area there, so perspective does not bias the centre).

use image::{GrayImage, Luma, RgbImage};
use imageproc::region_labelling::{Connectivity, connected_components};
use serde::{Deserialize, Serialize};

use crate::homography::Homography;

mod morphology;

/// One class of obstacles by colour. Hue in degrees (a range with `lo > hi` wraps through
/// 0°, as red does: `[340, 20]`), saturation and value in [0, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColorClass {
    /// Name (in logs and detections).
    pub name: String,
    /// Hue range (°).
    pub hue_deg: [f64; 2],
    /// Saturation range.
    #[serde(default = "ColorClass::default_saturation")]
    pub saturation: [f64; 2],
    /// Value (brightness) range.
    #[serde(default = "ColorClass::default_value")]
    pub value: [f64; 2],
}

impl ColorClass {
    fn default_saturation() -> [f64; 2] {
        [0.45, 1.0]
    }
    fn default_value() -> [f64; 2] {
        [0.25, 1.0]
    }

    /// A class of `name` with hue range `hue_deg` and the default saturation and value.
    pub fn new(name: &str, hue_deg: [f64; 2]) -> Self {
        Self { name: name.into(), hue_deg, saturation: Self::default_saturation(), value: Self::default_value() }
    }

    /// Red, green, blue and yellow: the classes of the rendered test scenes.
    pub fn defaults() -> Vec<Self> {
        vec![
            Self::new("red", [340.0, 20.0]),
            Self::new("green", [90.0, 150.0]),
            Self::new("blue", [200.0, 250.0]),
            Self::new("yellow", [45.0, 70.0]),
        ]
    }

    /// Check the ranges; the message names the offending one.
    pub fn validate(&self) -> Result<(), String> {
        let [h0, h1] = self.hue_deg;
        if !(h0.is_finite() && h1.is_finite() && (0.0..=360.0).contains(&h0) && (0.0..=360.0).contains(&h1)) {
            return Err(format!("class {:?}: hue_deg {:?} must lie in [0, 360]", self.name, self.hue_deg));
        }
        for (what, [a, b]) in [("saturation", self.saturation), ("value", self.value)] {
            if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b && b <= 1.0) {
                return Err(format!(
                    "class {:?}: {what} {:?} must be an increasing range in [0, 1]",
                    self.name,
                    [a, b]
                ));
            }
        }
        Ok(())
    }

    /// Whether (h °, s, v) is of this class.
    pub fn contains(&self, h: f64, s: f64, v: f64) -> bool {
        let [h0, h1] = self.hue_deg;
        let hue = if h0 <= h1 { h0 <= h && h <= h1 } else { h >= h0 || h <= h1 };
        hue && self.saturation[0] <= s && s <= self.saturation[1] && self.value[0] <= v && v <= self.value[1]
    }
}

/// Hue (°, [0, 360)), saturation and value ([0, 1]) of an RGB8 pixel.
pub fn hsv([r, g, b]: [u8; 3]) -> (f64, f64, f64) {
    let (r, g, b) = (r as f64 / 255.0, g as f64 / 255.0, b as f64 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    let h = if c <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / c).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / c + 2.0)
    } else {
        60.0 * ((r - g) / c + 4.0)
    };
    let s = if max > 0.0 { c / max } else { 0.0 };
    (h, s, max)
}

/// Tunables of blob detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BlobParams {
    /// Half-size of the square used to open and close each mask (px); 0 turns it off.
    /// Default 1 (a 3 × 3 square).
    pub morphology_px: u8,
    /// Blobs smaller than this are noise (px). Default 40.
    pub min_area_px: u32,
    /// At most this many blobs per class, the largest first. Default 32.
    pub max_blobs_per_class: usize,
}

impl Default for BlobParams {
    fn default() -> Self {
        Self { morphology_px: 1, min_area_px: 40, max_blobs_per_class: 32 }
    }
}

/// A connected region of one class.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Index of its class.
    pub class: usize,
    /// Area (px).
    pub area_px: u32,
    /// Centroid in the image (px, pixel centres at +0.5).
    pub centroid_px: [f64; 2],
    /// Bounds: min u, min v, max u, max v (px, inclusive).
    pub bounds_px: [u32; 4],
    /// Centroid on the table plane (m, robot frame x, y) when a homography was given.
    pub table_m: Option<[f64; 2]>,
    /// Area on the table plane (m²) when a homography was given.
    pub table_area_m2: Option<f64>,
    /// Whether the blob touches the image border (possibly cut off).
    pub at_border: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    n: u32,
    su: f64,
    sv: f64,
    bounds: [u32; 4],
    sx: f64,
    sy: f64,
    sw: f64,
}

/// Finds the blobs of every class in a frame; keeps its buffers between frames.
///
/// One pass over the frame gives each pixel its class (the first class whose ranges hold
/// it; pixels below every class's saturation or value are skipped on integer arithmetic
/// before any hue is computed) and marks the 32 × 32 tiles each class occurs in; morphology
/// and connected components then run on the bounding box of each 8-connected group of a
/// class's tiles only (groups are a whole empty tile apart, so no blob spans two), so a
/// frame costs one pass plus the objects' surroundings, not a pass per class.
#[derive(Debug, Clone)]
pub struct BlobDetector {
    classes: Vec<ColorClass>,
    params: BlobParams,
    class_of: Vec<u8>,
    tiles: Vec<bool>,
    /// The tiles the second band of rows marked.
    tiles_b: Vec<bool>,
    /// Bands of rows classified at once (default 1: since the pre-test runs on vector lanes
    /// a 640 × 480 frame's pass is shorter than handing half of it to a thread and back;
    /// BENCHMARKS.md, "Frame-to-command latency").
    threads: usize,
    group: Vec<u32>,
    regions: Vec<[u32; 4]>,
    acc: Vec<Acc>,
    morphology: morphology::Morphology,
    min_s: f64,
    min_v: f64,
}

impl BlobDetector {
    /// A detector of `classes` (at most 254).
    pub fn new(classes: Vec<ColorClass>, params: BlobParams) -> Result<Self, String> {
        if classes.is_empty() || classes.len() > 254 {
            return Err(format!("{} colour classes given: between 1 and 254 are needed", classes.len()));
        }
        for c in &classes {
            c.validate()?;
        }
        let min_s = classes.iter().map(|c| c.saturation[0]).fold(1.0, f64::min);
        let min_v = classes.iter().map(|c| c.value[0]).fold(1.0, f64::min);
        Ok(Self {
            classes,
            params,
            class_of: Vec::new(),
            tiles: Vec::new(),
            tiles_b: Vec::new(),
            threads: 1,
            group: Vec::new(),
            regions: Vec::new(),
            acc: Vec::new(),
            morphology: morphology::Morphology::default(),
            min_s,
            min_v,
        })
    }

    /// Classify a frame's pixels on `n` threads (1 or 2; default 1), each a band of rows:
    /// the same blobs either way.
    pub fn with_threads(mut self, n: usize) -> Self {
        self.threads = n.clamp(1, 2);
        self
    }

    /// The classes.
    pub fn classes(&self) -> &[ColorClass] {
        &self.classes
    }

    /// The blobs of `img` into `out` (cleared first), per class largest first; with `to_table`
    /// each blob also gets its centroid and area on the table plane.
    pub fn detect(&mut self, img: &RgbImage, to_table: Option<&Homography>, out: &mut Vec<Blob>) {
        out.clear();
        let (w, h) = img.dimensions();
        self.class_of.clear();
        self.class_of.resize((w * h) as usize, 0);
        let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let nt = (tw * th) as usize;
        self.tiles.clear();
        self.tiles.resize(nt * self.classes.len(), false);
        let split = if self.threads > 1 && h >= 64 { h / 2 } else { h };
        let (raw_a, raw_b) = img.as_raw().split_at((split * w * 3) as usize);
        let (class_a, class_b) = self.class_of.split_at_mut((split * w) as usize);
        let pass = Classify { classes: &self.classes, min_s: self.min_s, min_v: self.min_v, w, tw, nt };
        if split < h {
            self.tiles_b.clear();
            self.tiles_b.resize(self.tiles.len(), false);
            let (tiles_a, tiles_b) = (&mut self.tiles, &mut self.tiles_b);
            crate::bands::both(|| pass.rows(raw_a, 0, class_a, tiles_a), || pass.rows(raw_b, split, class_b, tiles_b));
            for (t, b) in self.tiles.iter_mut().zip(&self.tiles_b) {
                *t |= *b;
            }
        } else {
            pass.rows(raw_a, 0, class_a, &mut self.tiles);
        }
        let k = self.params.morphology_px as u32;
        for c in 0..self.classes.len() {
            tile_groups(&self.tiles[c * nt..(c + 1) * nt], tw, th, &mut self.group, &mut self.regions);
            let first = out.len();
            for r in 0..self.regions.len() {
                let [tu0, tv0, tu1, tv1] = self.regions[r];
                let bx = [tu0 * TILE, tv0 * TILE, ((tu1 + 1) * TILE).min(w) - 1, ((tv1 + 1) * TILE).min(h) - 1];
                self.region(img.dimensions(), (c, r as u32), bx, k, to_table, out);
            }
            out[first..].sort_by_key(|b| std::cmp::Reverse(b.area_px));
            out.truncate(first + (out.len() - first).min(self.params.max_blobs_per_class));
        }
    }

    /// The blobs of class `c` in tile group `g`, within its pixel box `bx` (inclusive; only
    /// the group's tiles count, should the box hold another group's).
    fn region(
        &mut self,
        (w, h): (u32, u32),
        (c, g): (usize, u32),
        bx: [u32; 4],
        k: u32,
        to_table: Option<&Homography>,
        out: &mut Vec<Blob>,
    ) {
        {
            // The box, padded so that closing can grow into it.
            let pad = 2 * k + 1;
            let (u0, v0) = (bx[0].saturating_sub(pad), bx[1].saturating_sub(pad));
            let (u1, v1) = ((bx[2] + pad).min(w - 1), (bx[3] + pad).min(h - 1));
            let (cw, ch) = (u1 - u0 + 1, v1 - v0 + 1);
            let tag = c as u8 + 1;
            let tw = w.div_ceil(TILE);
            let mut mask = GrayImage::from_fn(cw, ch, |x, y| {
                let (u, v) = (u0 + x, v0 + y);
                let mine = self.class_of[(v * w + u) as usize] == tag
                    && self.group[((v / TILE) * tw + u / TILE) as usize] == g;
                Luma([if mine { 255 } else { 0 }])
            });
            if k > 0 {
                let (mw, mh, k) = (cw as usize, ch as usize, k as usize);
                self.morphology.open(&mut mask, mw, mh, k);
                self.morphology.close(&mut mask, mw, mh, k);
            }
            let labels = connected_components(&mask, Connectivity::Eight, Luma([0u8]));
            self.acc.clear();
            for (x, y, l) in labels.enumerate_pixels() {
                let l = l.0[0] as usize;
                if l == 0 {
                    continue;
                }
                if self.acc.len() < l {
                    self.acc.resize(l, Acc { bounds: [u32::MAX, u32::MAX, 0, 0], ..Acc::default() });
                }
                let (u, v) = (u0 + x, v0 + y);
                let a = &mut self.acc[l - 1];
                let (uc, vc) = (u as f64 + 0.5, v as f64 + 0.5);
                a.n += 1;
                a.su += uc;
                a.sv += vc;
                a.bounds = [a.bounds[0].min(u), a.bounds[1].min(v), a.bounds[2].max(u), a.bounds[3].max(v)];
                if let Some(hm) = to_table
                    && let Some(([x, y], area)) = hm.map_with_area([uc, vc])
                {
                    a.sx += x * area;
                    a.sy += y * area;
                    a.sw += area;
                }
            }
            for a in self.acc.iter().filter(|a| a.n >= self.params.min_area_px.max(1)) {
                let n = a.n as f64;
                let table = (to_table.is_some() && a.sw > 0.0).then(|| [a.sx / a.sw, a.sy / a.sw]);
                let b = a.bounds;
                out.push(Blob {
                    class: c,
                    area_px: a.n,
                    centroid_px: [a.su / n, a.sv / n],
                    bounds_px: b,
                    table_m: table,
                    table_area_m2: table.map(|_| a.sw),
                    at_border: b[0] == 0 || b[1] == 0 || b[2] + 1 >= w || b[3] + 1 >= h,
                });
            }
        }
    }
}

/// The class pass over a band of rows: each pixel's class, and the tiles each class is in.
struct Classify<'a> {
    classes: &'a [ColorClass],
    min_s: f64,
    min_v: f64,
    w: u32,
    tw: u32,
    nt: usize,
}

impl Classify<'_> {
    /// The rows from `v0` whose RGB bytes are `raw` into `class_of` (theirs) and `tiles`.
    fn rows(&self, raw: &[u8], v0: u32, class_of: &mut [u8], tiles: &mut [bool]) {
        // Integer pre-test, on 16-bit lanes without branches (it vectorizes): chroma·64 <
        // ⌊min_s·64⌋·max or max < ⌊min_v·255⌋ is no class (as conservative as the exact test
        // needs). It runs over a block of pixels first: most blocks of a frame hold no pixel
        // of any class.
        let (s_64, v_min) = ((self.min_s * 64.0).floor() as u16, (self.min_v * 255.0).floor().min(255.0) as u16);
        let (w, tw, nt) = (self.w, self.tw, self.nt);
        let maybe = |p: &[u8]| {
            let (r, g, b) = (u16::from(p[0]), u16::from(p[1]), u16::from(p[2]));
            let (max, min) = (r.max(g).max(b), r.min(g).min(b));
            (max >= v_min) & ((max - min) * 64 >= s_64 * max) & (max != min)
        };
        const BLOCK: usize = 16;
        let block_maybe = |c: &[u8; 3 * BLOCK]| c.chunks_exact(3).fold(false, |any, p| any | maybe(p));
        for (bi, block) in raw.chunks(3 * BLOCK).enumerate() {
            let pass = match <&[u8; 3 * BLOCK]>::try_from(block) {
                Ok(full) => block_maybe(full),
                Err(_) => block.chunks_exact(3).any(maybe),
            };
            if !pass {
                continue;
            }
            for (j, p) in block.chunks_exact(3).enumerate() {
                if !maybe(p) {
                    continue;
                }
                let (hh, s, vv) = hsv([p[0], p[1], p[2]]);
                if let Some(c) = self.classes.iter().position(|class| class.contains(hh, s, vv)) {
                    let i = bi * BLOCK + j;
                    class_of[i] = c as u8 + 1;
                    let (u, v) = (i as u32 % w, v0 + i as u32 / w);
                    tiles[c * nt + ((v / TILE) * tw + u / TILE) as usize] = true;
                }
            }
        }
    }
}

/// Tile edge (px) of the region search.
const TILE: u32 = 32;

/// The bounding boxes (in tiles, inclusive) of the 8-connected groups of marked tiles.
fn tile_groups(marked: &[bool], tw: u32, th: u32, group: &mut Vec<u32>, regions: &mut Vec<[u32; 4]>) {
    group.clear();
    group.resize(marked.len(), u32::MAX);
    regions.clear();
    let mut stack = Vec::new();
    for start in 0..marked.len() {
        if !marked[start] || group[start] != u32::MAX {
            continue;
        }
        let g = regions.len() as u32;
        let (su, sv) = (start as u32 % tw, start as u32 / tw);
        let mut bx = [su, sv, su, sv];
        group[start] = g;
        stack.push(start);
        while let Some(t) = stack.pop() {
            let (u, v) = (t as u32 % tw, t as u32 / tw);
            bx = [bx[0].min(u), bx[1].min(v), bx[2].max(u), bx[3].max(v)];
            for dv in -1i64..=1 {
                for du in -1i64..=1 {
                    let (nu, nv) = (u as i64 + du, v as i64 + dv);
                    if nu < 0 || nv < 0 || nu >= tw as i64 || nv >= th as i64 {
                        continue;
                    }
                    let n = (nv as u32 * tw + nu as u32) as usize;
                    if marked[n] && group[n] == u32::MAX {
                        group[n] = g;
                        stack.push(n);
                    }
                }
            }
        }
        regions.push(bx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_of_primaries() {
        assert_eq!(hsv([255, 0, 0]), (0.0, 1.0, 1.0));
        let (h, s, v) = hsv([0, 255, 0]);
        assert!((h - 120.0).abs() < 1e-9 && s == 1.0 && v == 1.0);
        let (h, ..) = hsv([0, 0, 255]);
        assert!((h - 240.0).abs() < 1e-9);
        assert_eq!(hsv([128, 128, 128]).1, 0.0);
    }

    #[test]
    fn red_wraps_through_zero() {
        let red = ColorClass::new("red", [340.0, 20.0]);
        assert!(red.contains(350.0, 0.9, 0.9) && red.contains(5.0, 0.9, 0.9));
        assert!(!red.contains(180.0, 0.9, 0.9) && !red.contains(5.0, 0.1, 0.9));
    }

    #[test]
    fn two_squares_two_blobs_and_a_speck_removed() {
        let mut img = RgbImage::from_pixel(64, 48, image::Rgb([200, 200, 200]));
        for v in 10..20 {
            for u in 5..15 {
                img.put_pixel(u, v, image::Rgb([220, 20, 20]));
            }
        }
        for v in 30..44 {
            for u in 40..50 {
                img.put_pixel(u, v, image::Rgb([220, 20, 20]));
            }
        }
        img.put_pixel(30, 5, image::Rgb([220, 20, 20]));
        let mut d = BlobDetector::new(ColorClass::defaults(), BlobParams { min_area_px: 4, ..BlobParams::default() })
            .expect("classes");
        let mut out = Vec::new();
        d.detect(&img, None, &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0].area_px, 140);
        assert_eq!(out[0].centroid_px, [45.0, 37.0]);
        assert_eq!(out[1].centroid_px, [10.0, 15.0]);
        assert!(!out[0].at_border);
    }

    #[test]
    fn bad_ranges_are_named() {
        let mut c = ColorClass::new("x", [0.0, 400.0]);
        assert!(c.validate().expect_err("hue").contains("hue_deg"));
        c.hue_deg = [0.0, 10.0];
        c.value = [0.9, 0.1];
        assert!(c.validate().expect_err("value").contains("value"));
    }
}
