//! Camera images: [`ImageFrame`] (owned) and [`ImageView`] (borrowed, zero-copy from the wire).

/// The pixel layout of an image.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum PixelFormat {
    /// 8-bit grey.
    Mono8 = 1,
    /// 16-bit grey, little-endian.
    Mono16 = 2,
    /// 8-bit red, green, blue.
    Rgb8 = 3,
    /// 8-bit blue, green, red.
    Bgr8 = 4,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub const fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Mono8 => 1,
            PixelFormat::Mono16 => 2,
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3,
        }
    }

    /// Channels per pixel.
    pub const fn channels(self) -> usize {
        match self {
            PixelFormat::Mono8 | PixelFormat::Mono16 => 1,
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3,
        }
    }

    /// The wire code.
    pub const fn code(self) -> u32 {
        self as u32
    }

    /// The format of a wire code, if it is one.
    pub const fn from_code(code: u32) -> Option<PixelFormat> {
        match code {
            1 => Some(PixelFormat::Mono8),
            2 => Some(PixelFormat::Mono16),
            3 => Some(PixelFormat::Rgb8),
            4 => Some(PixelFormat::Bgr8),
            _ => None,
        }
    }

    /// The Foxglove / ROS encoding name (`mono8`, `mono16`, `rgb8`, `bgr8`).
    pub const fn name(self) -> &'static str {
        match self {
            PixelFormat::Mono8 => "mono8",
            PixelFormat::Mono16 => "mono16",
            PixelFormat::Rgb8 => "rgb8",
            PixelFormat::Bgr8 => "bgr8",
        }
    }
}

/// Why image dimensions do not fit the data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ImageError {
    /// The stride is shorter than one row of pixels.
    #[error("stride {stride} is less than width {width} x {bpp} bytes per pixel")]
    StrideTooSmall {
        /// Row stride in bytes.
        stride: u32,
        /// Width in pixels.
        width: u32,
        /// Bytes per pixel.
        bpp: usize,
    },
    /// The data is shorter than `stride * height`.
    #[error("image data has {found} bytes, {width}x{height} with stride {stride} needs {needed}")]
    DataTooShort {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Row stride in bytes.
        stride: u32,
        /// Bytes needed.
        needed: usize,
        /// Bytes present.
        found: usize,
    },
}

/// Bytes `stride * height`, checked against the dimensions.
pub fn image_bytes(width: u32, height: u32, stride: u32, format: PixelFormat) -> Result<usize, ImageError> {
    let bpp = format.bytes_per_pixel();
    if (stride as usize) < width as usize * bpp {
        return Err(ImageError::StrideTooSmall { stride, width, bpp });
    }
    Ok(stride as usize * height as usize)
}

/// A borrowed image: `height` rows of `stride` bytes, each starting with `width` pixels.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ImageView<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes from one row to the next.
    pub stride: u32,
    /// Pixel layout.
    pub format: PixelFormat,
    /// `stride * height` bytes.
    pub data: &'a [u8],
}

impl<'a> ImageView<'a> {
    /// A validated view.
    pub fn new(width: u32, height: u32, stride: u32, format: PixelFormat, data: &'a [u8]) -> Result<Self, ImageError> {
        let needed = image_bytes(width, height, stride, format)?;
        if data.len() < needed {
            return Err(ImageError::DataTooShort {
                width,
                height,
                stride,
                needed,
                found: data.len(),
            });
        }
        Ok(ImageView {
            width,
            height,
            stride,
            format,
            data: &data[..needed],
        })
    }

    /// The pixel bytes of row `y` (without stride padding).
    pub fn row(&self, y: u32) -> Option<&'a [u8]> {
        if y >= self.height {
            return None;
        }
        let start = y as usize * self.stride as usize;
        self.data
            .get(start..start + self.width as usize * self.format.bytes_per_pixel())
    }

    /// An owned copy.
    pub fn to_owned(&self) -> ImageFrame {
        ImageFrame {
            width: self.width,
            height: self.height,
            stride: self.stride,
            format: self.format,
            data: self.data.to_vec(),
        }
    }
}

/// An owned image.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes from one row to the next.
    pub stride: u32,
    /// Pixel layout.
    pub format: PixelFormat,
    /// `stride * height` bytes.
    pub data: Vec<u8>,
}

impl ImageFrame {
    /// A black image with a tight stride.
    pub fn new(width: u32, height: u32, format: PixelFormat) -> Self {
        let stride = width * format.bytes_per_pixel() as u32;
        ImageFrame {
            width,
            height,
            stride,
            format,
            data: vec![0; stride as usize * height as usize],
        }
    }

    /// The borrowed view (validated).
    pub fn view(&self) -> Result<ImageView<'_>, ImageError> {
        ImageView::new(self.width, self.height, self.stride, self.format, &self.data)
    }
}
