//! Buffers reused across frames: a free list keyed by (size class, usage). A frame of the same
//! size as the last one allocates nothing; sizes are rounded up to a class (four steps per power
//! of two, so at most 25% slack) so that nearby sizes share buffers too.
use std::collections::HashMap;

/// Free buffers kept beyond this many bytes are dropped, so one huge frame does not pin memory.
const MAX_FREE_BYTES: u64 = 512 << 20;

#[derive(Default)]
pub struct BufferPool {
    free: HashMap<(u64, wgpu::BufferUsages), Vec<wgpu::Buffer>>,
    free_bytes: u64,
    /// Buffers created since the pool was made (a test checks reuse through it).
    pub created: usize,
}

/// The allocation size for a request of `size` bytes: at least 256, and k·2^(e−2) for k in 4..=7.
pub fn size_class(size: u64) -> u64 {
    let size = size.max(256);
    let e = 63 - size.leading_zeros() as u64; // 2^e <= size < 2^(e+1)
    let step = 1u64 << (e - 2);
    size.div_ceil(step) * step
}

impl BufferPool {
    /// A buffer of at least `size` bytes with exactly `usage`.
    pub fn get(
        &mut self,
        device: &wgpu::Device,
        size: u64,
        usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        let class = size_class(size);
        if let Some(b) = self.free.get_mut(&(class, usage)).and_then(|v| v.pop()) {
            self.free_bytes -= class;
            return b;
        }
        self.created += 1;
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("irfuse pool"),
            size: class,
            usage,
            mapped_at_creation: false,
        })
    }

    /// Returns a buffer obtained from [`BufferPool::get`].
    pub fn put(&mut self, buf: wgpu::Buffer) {
        let class = buf.size();
        if self.free_bytes + class > MAX_FREE_BYTES {
            return;
        }
        self.free_bytes += class;
        self.free.entry((class, buf.usage())).or_default().push(buf);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_round_up_with_bounded_slack() {
        assert_eq!(size_class(1), 256);
        assert_eq!(size_class(256), 256);
        assert_eq!(size_class(257), 320);
        for s in [1000u64, 4097, 1 << 20, 3 * 1920 * 1080 + 7] {
            let c = size_class(s);
            assert!(c >= s && (c - s) * 4 <= s, "{s} -> {c}");
            assert_eq!(size_class(c), c);
        }
    }
}
