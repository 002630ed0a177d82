//! The map loader: any bytes are either an error or a picture that the
//! water classifier and the truth mask turn into grids of its size.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rhplan::config::decode_picture;
use rhplan::map::{classify, mask_from_image, Classifier};

fuzz_target!(|data: &[u8]| {
    if let Ok(img) = decode_picture("fuzz", data) {
        let (w, h) = (img.width() as usize, img.height() as usize);
        if w * h > 4_000_000 {
            return; // valid, but slow to classify in a fuzz loop
        }
        let prior = classify(&img.to_rgb8(), 1.0, &Classifier::default());
        let truth = mask_from_image(&img.to_luma8(), 1.0);
        assert_eq!((prior.rows(), prior.cols()), (h, w));
        assert_eq!((truth.rows(), truth.cols()), (h, w));
    }
});
