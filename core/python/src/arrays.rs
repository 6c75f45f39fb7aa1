//! numpy arrays that view tensor memory in place: the payload of a received sample, read
//! only, or of a loaned one, writable. The array keeps the object that owns the memory
//! (its base) alive, so the memory outlives every view of it.

use gradeflow_core::tensor::DType;
use numpy::npyffi::{self, NPY_ARRAY_ALIGNED, NPY_ARRAY_C_CONTIGUOUS, NPY_ARRAY_WRITEABLE};
use numpy::{Complex32, PyArrayDescr, PyArrayDescrMethods, PyUntypedArray};
use numpy::{PY_ARRAY_API, dtype};
use pyo3::prelude::*;
use std::os::raw::{c_int, c_void};

/// The numpy dtype of a tensor dtype.
pub fn numpy_dtype(py: Python<'_>, d: DType) -> Bound<'_, PyArrayDescr> {
    match d {
        DType::U8 => dtype::<u8>(py),
        DType::U16 => dtype::<u16>(py),
        DType::I16 => dtype::<i16>(py),
        DType::I32 => dtype::<i32>(py),
        DType::U32 => dtype::<u32>(py),
        DType::U64 => dtype::<u64>(py),
        DType::F32 => dtype::<f32>(py),
        DType::F64 => dtype::<f64>(py),
        DType::C32 => dtype::<Complex32>(py),
    }
}

/// Whether a numpy dtype is exactly the tensor dtype `d` (byte order included).
pub fn is_dtype(py: Python<'_>, descr: &Bound<'_, PyArrayDescr>, d: DType) -> bool {
    descr.is_equiv_to(&numpy_dtype(py, d))
}

/// Whether a view may be written.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    Writable,
}

/// A C-contiguous array of `shape` and dtype `d` over `len` bytes at `data`, whose base is
/// `owner`.
///
/// # Safety
/// `data` must point to at least `len` bytes, the tensor's size, that stay valid (and, for
/// a writable view, unaliased by Rust references) for as long as `owner` lives.
pub unsafe fn view<'py>(
    owner: Bound<'py, PyAny>,
    d: DType,
    shape: &[u64],
    data: *const u8,
    len: usize,
    access: Access,
) -> PyResult<Bound<'py, PyUntypedArray>> {
    let py = owner.py();
    debug_assert_eq!(d.payload_bytes(shape).ok(), Some(len));
    let mut dims: Vec<npyffi::npy_intp> = shape.iter().map(|&n| n as npyffi::npy_intp).collect();
    let mut flags = NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED;
    if access == Access::Writable {
        flags |= NPY_ARRAY_WRITEABLE;
    }
    // SAFETY: the descriptor reference is stolen by the call; dims has `nd` entries; the
    // caller vouches for the memory, and the base set below keeps its owner alive.
    unsafe {
        let array = PY_ARRAY_API.PyArray_NewFromDescr(
            py,
            npyffi::get_type_object(py, npyffi::NpyTypes::PyArray_Type),
            numpy_dtype(py, d).into_dtype_ptr(),
            dims.len() as c_int,
            dims.as_mut_ptr(),
            std::ptr::null_mut(),
            data as *mut c_void,
            flags,
            std::ptr::null_mut(),
        );
        let array = Bound::from_owned_ptr_or_err(py, array)?;
        if PY_ARRAY_API.PyArray_SetBaseObject(
            py,
            array.as_ptr() as *mut npyffi::PyArrayObject,
            owner.into_ptr(),
        ) != 0
        {
            return Err(PyErr::fetch(py));
        }
        Ok(array.cast_into_unchecked())
    }
}
