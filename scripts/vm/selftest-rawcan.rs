// Std-only probe used by scripts/vm/selftest: a glibc-dynamic Rust binary that
// sends and receives a frame on vcan0 over two CAN_RAW sockets, sets /dev/fb0
// to 800x480x16 with FBIOPUT_VSCREENINFO and mmaps it, and runs threads.
// Build: rustc --edition 2021 -O -o rawcan scripts/vm/selftest-rawcan.rs
use std::collections::HashMap;
use std::ffi::c_void;
use std::fs::OpenOptions;
use std::os::raw::{c_char, c_int, c_long, c_uint, c_ulong};
use std::os::unix::io::AsRawFd;

extern "C" {
    fn socket(domain: c_int, ty: c_int, proto: c_int) -> c_int;
    fn bind(fd: c_int, addr: *const c_void, len: u32) -> c_int;
    fn setsockopt(fd: c_int, level: c_int, name: c_int, val: *const c_void, len: u32) -> c_int;
    fn ioctl(fd: c_int, req: c_ulong, ...) -> c_int;
    fn write(fd: c_int, buf: *const c_void, n: usize) -> isize;
    fn read(fd: c_int, buf: *mut c_void, n: usize) -> isize;
    fn if_nametoindex(name: *const c_char) -> c_uint;
    fn mmap(addr: *mut c_void, len: usize, prot: c_int, flags: c_int, fd: c_int, off: c_long) -> *mut c_void;
    fn munmap(addr: *mut c_void, len: usize) -> c_int;
}

#[repr(C, align(8))]
struct SockaddrCan { family: u16, _pad: u16, ifindex: c_int, addr: [u64; 2] }

#[repr(C, align(8))]
#[derive(Default)]
struct CanFrame { id: u32, len: u8, _pad: u8, _res0: u8, _len8: u8, data: [u8; 8] }

fn err(what: &str) -> ! {
    eprintln!("{what}: {}", std::io::Error::last_os_error());
    std::process::exit(1)
}

fn open_can(ifindex: c_int) -> c_int {
    let fd = unsafe { socket(29 /* PF_CAN */, 3 /* SOCK_RAW */, 1 /* CAN_RAW */) };
    if fd < 0 { err("socket(PF_CAN)") }
    let addr = SockaddrCan { family: 29, _pad: 0, ifindex, addr: [0; 2] };
    if unsafe { bind(fd, &addr as *const _ as *const c_void, std::mem::size_of::<SockaddrCan>() as u32) } < 0 {
        err("bind vcan0")
    }
    let tv: [c_long; 2] = [5, 0]; // SO_RCVTIMEO 5 s
    unsafe { setsockopt(fd, 1 /* SOL_SOCKET */, 20 /* SO_RCVTIMEO */, tv.as_ptr() as *const c_void, 16) };
    fd
}

fn main() {
    let ifindex = unsafe { if_nametoindex(b"vcan0\0".as_ptr() as *const c_char) } as c_int;
    if ifindex == 0 { err("if_nametoindex(vcan0)") }
    let (tx, rx) = (open_can(ifindex), open_can(ifindex));
    let mut f = CanFrame { id: 0x123, len: 4, ..Default::default() };
    f.data[..4].copy_from_slice(&[0xde, 0xad, 0xbe, 0xef]);
    let n = std::mem::size_of::<CanFrame>();
    if unsafe { write(tx, &f as *const _ as *const c_void, n) } != n as isize { err("write frame") }
    let mut g = CanFrame::default();
    if unsafe { read(rx, &mut g as *mut _ as *mut c_void, n) } != n as isize { err("read frame") }
    let data: Vec<String> = g.data[..g.len as usize].iter().map(|b| format!("{b:02x}")).collect();
    println!("recv id={:#x} len={} data={}", g.id, g.len, data.join(" "));

    let fb = OpenOptions::new().read(true).write(true).open("/dev/fb0").unwrap_or_else(|_| err("open /dev/fb0"));
    let fd = fb.as_raw_fd();
    let mut var = [0u32; 40]; // struct fb_var_screeninfo
    if unsafe { ioctl(fd, 0x4600 /* FBIOGET_VSCREENINFO */, var.as_mut_ptr()) } < 0 { err("FBIOGET_VSCREENINFO") }
    var[0] = 800; var[1] = 480; var[2] = 800; var[3] = 480; var[4] = 0; var[5] = 0; var[6] = 16;
    if unsafe { ioctl(fd, 0x4601 /* FBIOPUT_VSCREENINFO */, var.as_mut_ptr()) } < 0 { err("FBIOPUT_VSCREENINFO") }
    let mut fix = [0u8; 128]; // struct fb_fix_screeninfo
    if unsafe { ioctl(fd, 0x4602 /* FBIOGET_FSCREENINFO */, fix.as_mut_ptr()) } < 0 { err("FBIOGET_FSCREENINFO") }
    let line_length = u32::from_ne_bytes(fix[48..52].try_into().unwrap());
    println!("fb {}x{}x{} line_length={}", var[0], var[1], var[6], line_length);
    let len = (line_length * var[1]) as usize;
    let p = unsafe { mmap(std::ptr::null_mut(), len, 3, 1 /* MAP_SHARED */, fd, 0) };
    if p as isize == -1 { err("mmap /dev/fb0") }
    unsafe {
        std::ptr::write_bytes(p as *mut u8, 0xff, len);
        munmap(p, len);
    }

    let handles: Vec<_> = (0..4)
        .map(|i| std::thread::spawn(move || {
            let m: HashMap<u32, u32> = (0..1000).map(|k| (k, k * i)).collect();
            m.len()
        }))
        .collect();
    let total: usize = handles.into_iter().map(|h| h.join().unwrap()).sum();
    if total == 4000 { println!("threads ok") }
}
