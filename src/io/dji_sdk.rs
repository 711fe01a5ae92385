//! DJI R-JPEG temperatures through DJI's Thermal SDK (`libdirp`), loaded at run time.
//!
//! DJI's conversion from raw counts to °C is not published; only its Thermal SDK applies it. The
//! SDK is not part of irfuse (DJI's licence forbids redistributing it separately): the user
//! points irfuse at a folder holding `libdirp.so` (`dirp.dll`, `libdirp.dylib`) and its
//! `libv_*` companions, with `--dji-sdk DIR` or `IRFUSE_DJI_SDK`. Nothing is linked at build
//! time. See docs/RADIOMETRY.md ("DJI R-JPEG temperatures") for the measured behaviour.
//!
//! - `libdirp` opens its `libv_*` libraries by the names in `libv_list.ini`. SDK 1.3 and later
//!   find them beside `libdirp` on their own; earlier ones needed `LD_LIBRARY_PATH`. irfuse
//!   first loads each `libv_*` named there by absolute path with `RTLD_GLOBAL`, so a later
//!   `dlopen` by bare name resolves to the copy already in the process, whatever the search path.
//! - Loaded libraries are never unloaded (a C++ library with OpenMP threads does not survive
//!   `dlclose` reliably); each folder is loaded once per process.
//! - The SDK keeps process-wide state and is not documented as thread-safe: every call goes
//!   through one process-wide mutex, so parallel batch workers take turns.
//! - Measurement parameters are set with `dirp_set_measurement_params` and read back: the SDK
//!   rejects values outside its range with -3, but on some models silently clamps the reflected
//!   temperature (M30T, M3T, H30T: to −20..60 °C though it reports −40..500); a read-back that
//!   differs is an error too, never a silent clamp.

use crate::image::Plane;
use crate::{Error, Result};
use serde::Serialize;
use std::collections::HashMap;
use std::ffi::c_void;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// The environment variable naming the SDK folder when `--dji-sdk` is not given.
pub const ENV_VAR: &str = "IRFUSE_DJI_SDK";

/// The library file name of the SDK's entry point on this platform.
pub const LIB_NAME: &str = if cfg!(windows) {
    "libdirp.dll"
} else if cfg!(target_os = "macos") {
    "libdirp.dylib"
} else {
    "libdirp.so"
};

/// Name of a DIRP return code (dirp_api.h, `dirp_ret_code_e`).
pub fn code_name(code: i32) -> &'static str {
    match code {
        0 => "DIRP_SUCCESS",
        -1 => "DIRP_ERROR_MALLOC",
        -2 => "DIRP_ERROR_POINTER_NULL",
        -3 => "DIRP_ERROR_INVALID_PARAMS",
        -4 => "DIRP_ERROR_INVALID_RAW",
        -5 => "DIRP_ERROR_INVALID_HEADER",
        -6 => "DIRP_ERROR_INVALID_CURVE",
        -7 => "DIRP_ERROR_RJPEG_PARSE",
        -8 => "DIRP_ERROR_SIZE",
        -9 => "DIRP_ERROR_INVALID_HANDLE",
        -10 => "DIRP_ERROR_FORMAT_INPUT",
        -11 => "DIRP_ERROR_FORMAT_OUTPUT",
        -12 => "DIRP_ERROR_UNSUPPORTED_FUNC",
        -13 => "DIRP_ERROR_NOT_READY",
        -14 => "DIRP_ERROR_ACTIVATION",
        -15 => "DIRP_ERROR_INVALID_INI",
        -16 => "DIRP_ERROR_INVALID_SUB_DLL",
        -32 => "DIRP_ERROR_ADVANCED",
        -64 => "DIRP_ERROR_SUPER_MODE",
        _ => "unknown code",
    }
}

/// The four measurement parameters of `dirp_measurement_params_t`, in the SDK's units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct MeasurementParams {
    /// Object distance, metres.
    pub distance_m: f32,
    /// Relative humidity, percent.
    pub humidity_pct: f32,
    pub emissivity: f32,
    /// Reflected apparent temperature, °C.
    pub reflected_temp_c: f32,
}

/// The range `dirp_get_measurement_params_range` reports, [min, max] per parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ParamsRange {
    pub distance_m: [f32; 2],
    pub humidity_pct: [f32; 2],
    pub emissivity: [f32; 2],
    pub reflected_temp_c: [f32; 2],
}

/// Values that replace the file's own measurement parameters (None keeps the file's).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Overrides {
    pub emissivity: Option<f64>,
    /// Metres.
    pub distance_m: Option<f64>,
    /// Relative humidity as a fraction 0..1 (as for FLIR files); the SDK gets percent.
    pub humidity: Option<f64>,
    /// °C.
    pub reflected_temp_c: Option<f64>,
}

impl Overrides {
    pub fn is_empty(&self) -> bool {
        *self == Overrides::default()
    }
}

/// Temperatures of one file and the parameters they were computed with.
#[derive(Clone, Debug)]
pub struct Measurement {
    pub celsius: Plane<f32>,
    /// The parameters stored in the file.
    pub file_params: MeasurementParams,
    /// The parameters used (the file's, with the overrides applied).
    pub params: MeasurementParams,
    pub range: ParamsRange,
    /// `dirp_get_rjpeg_version`: R-JPEG, header and curve versions.
    pub rjpeg_version: [u32; 3],
    /// What was left as the file had it, and why.
    pub notes: Vec<String>,
}

type CreateFn = unsafe extern "C" fn(*const u8, i32, *mut *mut c_void) -> i32;
type HandleFn = unsafe extern "C" fn(*mut c_void) -> i32;
type HandlePtrFn = unsafe extern "C" fn(*mut c_void, *mut c_void) -> i32;
type MeasureExFn = unsafe extern "C" fn(*mut c_void, *mut f32, i32) -> i32;
type VerboseFn = unsafe extern "C" fn(i32) -> i32;
type VersionFn = unsafe extern "C" fn(*mut c_void) -> i32;

/// A loaded SDK: its folder, API version and entry points.
pub struct DjiSdk {
    pub dir: PathBuf,
    /// `dirp_get_api_version` (e.g. 0x13).
    pub api_version: u32,
    create: CreateFn,
    destroy: HandleFn,
    resolution: HandlePtrFn,
    get_params: HandlePtrFn,
    set_params: HandlePtrFn,
    get_range: HandlePtrFn,
    rjpeg_version: HandlePtrFn,
    measure_ex: MeasureExFn,
    // Kept so the entry points stay valid: never dropped (see the module notes).
    _libs: Vec<libloading::Library>,
}

impl std::fmt::Debug for DjiSdk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DjiSdk")
            .field("dir", &self.dir)
            .field("api_version", &self.api_version)
            .finish()
    }
}

/// Every SDK call runs under this lock.
fn sdk_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

fn loaded() -> &'static Mutex<HashMap<PathBuf, Arc<DjiSdk>>> {
    static LOADED: OnceLock<Mutex<HashMap<PathBuf, Arc<DjiSdk>>>> = OnceLock::new();
    LOADED.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The SDK folder: `cli` when given, else `IRFUSE_DJI_SDK` when set and not empty.
pub fn resolve_dir(cli: Option<&Path>) -> Option<PathBuf> {
    cli.map(Path::to_path_buf).or_else(|| {
        std::env::var_os(ENV_VAR)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    })
}

/// The refusal of DJI temperatures for `file` when no SDK is given: a [`Error::BadOption`] for
/// `dji_sdk` that also names `raw` (the raw counts, which need no SDK).
pub fn no_sdk_error(file: &Path) -> Error {
    Error::bad_option(
        "dji_sdk",
        format!(
            "{}: DJI R-JPEG temperatures need DJI's Thermal SDK, which is not part of irfuse: \
             download it from https://www.dji.com/downloads/softwares/dji-thermal-sdk and give \
             its library folder (the one holding {LIB_NAME} and the libv_* libraries) with \
             `dji_sdk` DIR or {ENV_VAR}=DIR; `raw` writes the raw counts without it",
            file.display()
        ),
    )
}

/// The `libv_*` library names of `libv_list.ini`'s release section for this platform (empty when
/// the file is missing or has none).
fn companion_names(dir: &Path) -> Vec<String> {
    let Ok(text) = std::fs::read_to_string(dir.join("libv_list.ini")) else {
        return Vec::new();
    };
    let section = if cfg!(windows) {
        "[windows_release_dll_list]"
    } else {
        "[linux_release_dll_list]"
    };
    let mut inside = false;
    let mut out = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            inside = line.eq_ignore_ascii_case(section);
            continue;
        }
        if let (true, Some((_, name))) = (inside, line.split_once('=')) {
            let name = name.trim();
            // Bare file names only: the ini must not make irfuse load something elsewhere.
            if !name.is_empty() && !name.contains(['/', '\\']) {
                out.push(name.to_string());
            }
        }
    }
    out
}

#[cfg(unix)]
fn open_global(path: &Path) -> std::result::Result<libloading::Library, libloading::Error> {
    use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
    // SAFETY: loading a shared library runs its initialisers; the user chose this folder as
    // DJI's SDK, which is what every caller of this module asks for.
    unsafe { Library::open(Some(path), RTLD_NOW | RTLD_GLOBAL) }.map(Into::into)
}

#[cfg(not(unix))]
fn open_global(path: &Path) -> std::result::Result<libloading::Library, libloading::Error> {
    // SAFETY: as above.
    unsafe { libloading::Library::new(path) }
}

/// Loads the SDK in `dir` (once per process; later calls return the same one).
pub fn load(dir: &Path) -> Result<Arc<DjiSdk>> {
    let bad = |why: String| {
        Error::bad_option(
            "dji_sdk",
            format!(
                "`dji_sdk` {}: not a usable DJI Thermal SDK folder: {why}",
                dir.display()
            ),
        )
    };
    let key = std::fs::canonicalize(dir).map_err(|e| bad(e.to_string()))?;
    let mut cache = loaded().lock().unwrap_or_else(|p| p.into_inner());
    if let Some(sdk) = cache.get(&key) {
        return Ok(sdk.clone());
    }
    let main = key.join(LIB_NAME);
    if !main.is_file() {
        return Err(bad(format!("{LIB_NAME} is missing")));
    }
    let _guard = sdk_lock();
    let mut libs = Vec::new();
    for name in companion_names(&key) {
        let p = key.join(&name);
        if p.is_file() {
            libs.push(open_global(&p).map_err(|e| bad(format!("cannot load {name}: {e}")))?);
        }
    }
    let lib = open_global(&main).map_err(|e| bad(format!("cannot load {LIB_NAME}: {e}")))?;
    macro_rules! sym {
        ($name:literal, $t:ty) => {{
            // SAFETY: the symbol is DJI's documented C function of this signature (dirp_api.h).
            let s: libloading::Symbol<$t> = unsafe { lib.get($name) }.map_err(|e| {
                bad(format!(
                    "{LIB_NAME} lacks {}: {e}",
                    String::from_utf8_lossy(&$name[..$name.len() - 1])
                ))
            })?;
            *s
        }};
    }
    let create = sym!(b"dirp_create_from_rjpeg\0", CreateFn);
    let destroy = sym!(b"dirp_destroy\0", HandleFn);
    let resolution = sym!(b"dirp_get_rjpeg_resolution\0", HandlePtrFn);
    let get_params = sym!(b"dirp_get_measurement_params\0", HandlePtrFn);
    let set_params = sym!(b"dirp_set_measurement_params\0", HandlePtrFn);
    let get_range = sym!(b"dirp_get_measurement_params_range\0", HandlePtrFn);
    let rjpeg_version = sym!(b"dirp_get_rjpeg_version\0", HandlePtrFn);
    let measure_ex = sym!(b"dirp_measure_ex\0", MeasureExFn);
    let verbose = sym!(b"dirp_set_verbose_level\0", VerboseFn);
    let api = sym!(b"dirp_get_api_version\0", VersionFn);
    // dirp_api_version_t is {uint32 api; char magic[8]}; a larger zeroed buffer leaves room.
    let mut version = [0u32; 8];
    // SAFETY: the functions are the SDK's; the buffer outsizes the struct.
    let api_version = unsafe {
        verbose(0);
        match api(version.as_mut_ptr().cast()) {
            0 => version[0],
            _ => 0,
        }
    };
    libs.push(lib);
    let sdk = Arc::new(DjiSdk {
        dir: key.clone(),
        api_version,
        create,
        destroy,
        resolution,
        get_params,
        set_params,
        get_range,
        rjpeg_version,
        measure_ex,
        _libs: libs,
    });
    cache.insert(key, sdk.clone());
    Ok(sdk)
}

/// Why the SDK failed on a file: the function and its return code.
#[derive(Clone, Debug, PartialEq)]
pub struct SdkFailure {
    pub function: &'static str,
    pub code: i32,
}

/// Closes a DIRP handle when dropped (also on early returns).
struct Handle<'a> {
    sdk: &'a DjiSdk,
    h: *mut c_void,
}

impl Drop for Handle<'_> {
    fn drop(&mut self) {
        // SAFETY: `h` came from dirp_create_from_rjpeg and is destroyed once.
        unsafe { (self.sdk.destroy)(self.h) };
    }
}

/// The SDK's parameter struct: four floats, then room for the fields later SDKs appended
/// (1.8 added an ambient temperature); those are read and written back untouched.
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct RawParams([f32; 16]);

impl RawParams {
    fn params(&self) -> MeasurementParams {
        MeasurementParams {
            distance_m: self.0[0],
            humidity_pct: self.0[1],
            emissivity: self.0[2],
            reflected_temp_c: self.0[3],
        }
    }
}

fn check(function: &'static str, code: i32) -> std::result::Result<(), SdkFailure> {
    if code == 0 {
        Ok(())
    } else {
        Err(SdkFailure { function, code })
    }
}

/// Largest accepted difference between a parameter set and read back (float rounding).
const READ_BACK_TOL: f32 = 1e-4;

impl DjiSdk {
    /// Temperatures of the R-JPEG `bytes` (the whole file), with `o` replacing the file's
    /// measurement parameters. `file` names the file in errors. With `soft_distance` (the
    /// distance is the frame's rangefinder reading, not the user's) a distance outside the SDK's
    /// range keeps the file's own, with a note, instead of failing.
    pub fn measure(
        &self,
        file: &Path,
        bytes: &[u8],
        o: &Overrides,
        soft_distance: bool,
    ) -> Result<Measurement> {
        let fail = |f: SdkFailure| {
            Error::InvalidInput(format!(
                "{}: DJI Thermal SDK ({}): {} returned {} ({})",
                file.display(),
                self.dir.display(),
                f.function,
                f.code,
                code_name(f.code)
            ))
        };
        let mut wanted = validate_overrides(o).map_err(|(option, m)| {
            Error::bad_option(
                option,
                format!("{}: DJI measurement parameters: {m}", file.display()),
            )
        })?;
        let size = i32::try_from(bytes.len()).map_err(|_| {
            Error::InvalidInput(format!(
                "{}: {} bytes is too large for the DJI Thermal SDK",
                file.display(),
                bytes.len()
            ))
        })?;
        let _guard = sdk_lock();
        let mut h: *mut c_void = std::ptr::null_mut();
        // SAFETY: `bytes` outlives the call; the SDK copies what it keeps.
        let rc = unsafe { (self.create)(bytes.as_ptr(), size, &mut h) };
        check("dirp_create_from_rjpeg", rc).map_err(fail)?;
        if h.is_null() {
            return Err(fail(SdkFailure {
                function: "dirp_create_from_rjpeg",
                code: -2,
            }));
        }
        let handle = Handle { sdk: self, h };
        let mut res = [0i32; 2];
        // SAFETY: dirp_resolution_t is two int32.
        check("dirp_get_rjpeg_resolution", unsafe {
            (self.resolution)(handle.h, res.as_mut_ptr().cast())
        })
        .map_err(fail)?;
        let (w, hgt) = (res[0], res[1]);
        if !(1..=16384).contains(&w) || !(1..=16384).contains(&hgt) {
            return Err(Error::InvalidInput(format!(
                "{}: DJI Thermal SDK reports a {w}x{hgt} frame",
                file.display()
            )));
        }
        let mut version = [0u32; 8];
        // SAFETY: dirp_rjpeg_version_t is three uint32; the buffer outsizes it.
        let rjpeg_version =
            match unsafe { (self.rjpeg_version)(handle.h, version.as_mut_ptr().cast()) } {
                0 => [version[0], version[1], version[2]],
                _ => [0; 3],
            };
        let mut range = [0f32; 16];
        // SAFETY: dirp_measurement_params_range_t is four {float min, max}; room to spare.
        check("dirp_get_measurement_params_range", unsafe {
            (self.get_range)(handle.h, range.as_mut_ptr().cast())
        })
        .map_err(fail)?;
        let range = ParamsRange {
            distance_m: [range[0], range[1]],
            humidity_pct: [range[2], range[3]],
            emissivity: [range[4], range[5]],
            reflected_temp_c: [range[6], range[7]],
        };
        let mut raw = RawParams::default();
        // SAFETY: the buffer outsizes dirp_measurement_params_t of every SDK version.
        check("dirp_get_measurement_params", unsafe {
            (self.get_params)(handle.h, (&mut raw as *mut RawParams).cast())
        })
        .map_err(fail)?;
        let file_params = raw.params();
        let mut params = file_params;
        let mut notes = Vec::new();
        if let (true, Some(d)) = (soft_distance, wanted[0]) {
            let [lo, hi] = range.distance_m;
            if !(lo..=hi).contains(&d) {
                wanted[0] = None;
                notes.push(format!(
                    "the rangefinder's {d} m is outside the DJI SDK's {lo}..{hi} m: the file's \
                     own object distance ({} m) is used for the temperatures",
                    file_params.distance_m
                ));
            } else {
                notes.push(format!(
                    "object distance {d} m: the laser rangefinder's (XMP LRFTargetDistance, \
                     scene distance auto)"
                ));
            }
        }
        if wanted.iter().any(Option::is_some) {
            let mut set = raw;
            for (k, v) in wanted.iter().enumerate() {
                if let Some(v) = v {
                    set.0[k] = *v;
                }
            }
            let out_of_range = |what: &str| {
                Error::InvalidInput(format!(
                    "{}: DJI Thermal SDK refuses the measurement parameters ({what}); its \
                     ranges for this file: distance {}..{} m, humidity {}..{} % \
                     ({}..{} as a fraction), emissivity {}..{}, reflected temperature {}..{} °C",
                    file.display(),
                    range.distance_m[0],
                    range.distance_m[1],
                    range.humidity_pct[0],
                    range.humidity_pct[1],
                    range.humidity_pct[0] / 100.0,
                    range.humidity_pct[1] / 100.0,
                    range.emissivity[0],
                    range.emissivity[1],
                    range.reflected_temp_c[0],
                    range.reflected_temp_c[1]
                ))
            };
            // SAFETY: as for get_params.
            let rc = unsafe { (self.set_params)(handle.h, (&mut set as *mut RawParams).cast()) };
            if rc == -3 {
                return Err(out_of_range(&format!(
                    "dirp_set_measurement_params returned -3 ({})",
                    code_name(-3)
                )));
            }
            check("dirp_set_measurement_params", rc).map_err(fail)?;
            let mut back = RawParams::default();
            // SAFETY: as above.
            check("dirp_get_measurement_params", unsafe {
                (self.get_params)(handle.h, (&mut back as *mut RawParams).cast())
            })
            .map_err(fail)?;
            let names = [
                "distance",
                "humidity",
                "emissivity",
                "reflected temperature",
            ];
            for ((name, want), got) in names.iter().zip(&set.0).zip(&back.0) {
                if (got - want).abs() > READ_BACK_TOL * want.abs().max(1.0) {
                    return Err(out_of_range(&format!(
                        "{name} {want} was changed to {got} by the SDK: this model accepts \
                         less than the reported range"
                    )));
                }
            }
            params = back.params();
        }
        let n = (w as usize) * (hgt as usize);
        let mut out = vec![0f32; n];
        // SAFETY: `out` holds w·h floats, the size passed in bytes.
        check("dirp_measure_ex", unsafe {
            (self.measure_ex)(handle.h, out.as_mut_ptr(), (n * 4) as i32)
        })
        .map_err(fail)?;
        drop(handle);
        Ok(Measurement {
            celsius: Plane::from_vec(w as usize, hgt as usize, out),
            file_params,
            params,
            range,
            rjpeg_version,
            notes,
        })
    }
}

/// °C of a DJI R-JPEG for [`crate::io::thermal::load_thermal_input_with`], with notes for the
/// report: None and a note on how to give an SDK when `opts` names none. `raw_size` is the raw
/// frame's size, which the SDK's must equal (the values share the gray frame's geometry).
pub fn dji_celsius(
    path: &Path,
    bytes: &[u8],
    raw_size: (usize, usize),
    opts: &crate::io::thermal::ThermalOptions,
) -> Result<(Option<Plane<f32>>, Vec<String>)> {
    let Some(dir) = &opts.dji_sdk else {
        return Ok((
            None,
            vec![format!(
                "DJI R-JPEG: raw counts only; temperatures need DJI's Thermal SDK \
                 (the `dji_sdk` option or {ENV_VAR}=DIR)"
            )],
        ));
    };
    let sdk = load(dir)?;
    let m = sdk.measure(
        path,
        bytes,
        &opts.measurement,
        opts.distance_from_rangefinder,
    )?;
    if (m.celsius.width, m.celsius.height) != raw_size {
        return Err(Error::Processing(format!(
            "{}: the DJI Thermal SDK gives a {}x{} frame, the file's raw frame is {}x{}",
            path.display(),
            m.celsius.width,
            m.celsius.height,
            raw_size.0,
            raw_size.1
        )));
    }
    let p = m.params;
    let mut notes = m.notes.clone();
    notes.insert(
        0,
        format!(
            "DJI R-JPEG: °C from DJI's Thermal SDK (API 0x{:x}) with distance {} m, humidity {} %, \
             emissivity {}, reflected temperature {} °C{}",
            sdk.api_version,
            p.distance_m,
            p.humidity_pct,
            p.emissivity,
            p.reflected_temp_c,
            if m.params == m.file_params {
                " (the file's own)"
            } else {
                ""
            }
        ),
    );
    Ok((Some(m.celsius), notes))
}

/// The overrides in the SDK's order and units (distance m, humidity %, emissivity, °C); values
/// that are no numbers are refused here (the SDK accepts NaN): Err names the field of
/// [`Overrides`] and says why, naming it as `` `name` ``.
fn validate_overrides(
    o: &Overrides,
) -> std::result::Result<[Option<f32>; 4], (&'static str, String)> {
    let mut out = [None; 4];
    let items = [
        ("distance_m", o.distance_m, 1.0),
        ("humidity", o.humidity, 100.0),
        ("emissivity", o.emissivity, 1.0),
        ("reflected_temp_c", o.reflected_temp_c, 1.0),
    ];
    for (k, (name, v, scale)) in items.into_iter().enumerate() {
        if let Some(v) = v {
            if !v.is_finite() {
                return Err((name, format!("`{name}` {v} is not a number")));
            }
            out[k] = Some((v * scale) as f32);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ini_names_are_read_from_the_release_section_only() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("libv_list.ini"),
            "[linux_debug_dll_list]\ndirp=libv_dirpd.so\n[linux_release_dll_list]\n\
             dirp=libv_dirp.so\n girp = libv_girp.so \nbad=../evil.so\n[other]\nx=y.so\n",
        )
        .unwrap();
        if cfg!(windows) {
            return;
        }
        assert_eq!(
            companion_names(dir.path()),
            vec!["libv_dirp.so".to_string(), "libv_girp.so".to_string()]
        );
        assert!(companion_names(&dir.path().join("none")).is_empty());
    }

    #[test]
    fn overrides_are_converted_and_nan_refused() {
        let o = Overrides {
            humidity: Some(0.7),
            emissivity: Some(0.9),
            ..Default::default()
        };
        let v = validate_overrides(&o).unwrap();
        assert_eq!(v, [None, Some(70.0), Some(0.9), None]);
        let nan = Overrides {
            distance_m: Some(f64::NAN),
            ..Default::default()
        };
        let (option, why) = validate_overrides(&nan).unwrap_err();
        assert_eq!(
            (option, why.as_str()),
            ("distance_m", "`distance_m` NaN is not a number")
        );
        assert_eq!(code_name(-7), "DIRP_ERROR_RJPEG_PARSE");
    }

    #[test]
    fn a_folder_without_the_library_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = load(dir.path()).unwrap_err().to_string();
        assert!(e.contains(LIB_NAME) && e.contains("`dji_sdk`"), "{e}");
        std::fs::write(dir.path().join(LIB_NAME), b"not a library").unwrap();
        let e = load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("cannot load"), "{e}");
        assert_eq!(
            load(&dir.path().join("missing")).unwrap_err().exit_code(),
            2
        );
    }
}
