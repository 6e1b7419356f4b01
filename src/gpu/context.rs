//! The standalone Vulkan context for the command line and the tests: loads the system loader at
//! run time, picks a device, creates one compute queue, optionally captures validation-layer
//! messages, and tears everything down in reverse order in `Drop`.

use crate::error::{Error, Result};
use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

/// Which validation the context turns on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Validation {
    #[default]
    /// No validation layers.
    Off,
    /// `VK_LAYER_KHRONOS_validation` with its core checks.
    Core,
    /// The layer with synchronization validation on as well.
    Synchronization,
}

/// How to create a [`Context`].
#[derive(Debug, Clone, Default)]
pub struct ContextOptions {
    /// A device index (as `tbn devices` lists) or a substring of its name; `None` picks the
    /// best: discrete, then integrated, then virtual, then CPU.
    pub device: Option<String>,
    /// Which validation layers to enable.
    pub validation: Validation,
    /// Pick a queue that also does graphics (for [`super::preview`]).
    pub graphics: bool,
}

/// What `tbn devices` prints about one physical device.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// Index in the loader's device list (what `--device N` takes).
    pub index: usize,
    /// The device name.
    pub name: String,
    /// What kind of device it is (a software driver such as lavapipe is [`DeviceKind::Cpu`]).
    pub kind: DeviceKind,
    /// Driver name and version string.
    pub driver: String,
    /// Vulkan version the device supports.
    pub api_version: String,
    /// Largest storage-buffer binding, in bytes.
    pub max_storage_buffer_range: u32,
    /// Largest dispatch per dimension, in workgroups.
    pub max_compute_work_group_count: [u32; 3],
    /// Largest single memory allocation, in bytes.
    pub max_memory_allocation_size: u64,
    /// Alignment of storage-buffer binding offsets, in bytes.
    pub min_storage_buffer_offset_alignment: u64,
    /// Nanoseconds per timestamp tick.
    pub timestamp_period: f32,
    /// Largest width or height of a 2D image, in pixels (`maxImageDimension2D`).
    pub max_image_dimension_2d: u32,
}

/// A Vulkan instance, device and compute queue owned by tbn.
pub struct Context {
    // Fields are destroyed explicitly in `Drop`, in reverse creation order.
    _entry: ash::Entry,
    instance: ash::Instance,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    messages: Arc<Mutex<Vec<String>>>,
    physical_device: vk::PhysicalDevice,
    device: ash::Device,
    queue: vk::Queue,
    queue_family: u32,
    timestamps: bool,
    info: DeviceInfo,
}

fn vk_error(what: &str) -> impl Fn(vk::Result) -> Error + '_ {
    move |result| Error::Gpu(format!("{what}: {result}"))
}

/// The address space a software Vulkan driver (lavapipe) needs to compile tbn's pipelines.
const SOFTWARE_DRIVER_ADDRESS_SPACE: u64 = 1536 << 20;

/// The address space below which tbn does not load Vulkan drivers at all: Mesa's drivers abort
/// the process when an allocation fails while they start (seen under `ulimit -v` 32 MiB).
const DRIVER_START_ADDRESS_SPACE: u64 = 512 << 20;

/// Refuses to load Vulkan drivers under an address-space limit below
/// [`DRIVER_START_ADDRESS_SPACE`], with a [`Error::GpuOutOfMemory`].
fn check_address_space_for_drivers() -> Result<()> {
    match crate::memory::address_space_limit() {
        Some(limit) if limit < DRIVER_START_ADDRESS_SPACE => Err(Error::GpuOutOfMemory(format!(
            "the address-space limit ({} MiB, ulimit -v) is below the {} MiB a Vulkan driver needs to start",
            limit >> 20,
            DRIVER_START_ADDRESS_SPACE >> 20
        ))),
        _ => Ok(()),
    }
}

/// The kind of a physical device, as Vulkan reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceKind {
    /// A discrete GPU.
    DiscreteGpu,
    /// A GPU integrated with the CPU.
    IntegratedGpu,
    /// A GPU of a virtual machine.
    VirtualGpu,
    /// Vulkan on the CPU: a software driver (lavapipe, SwiftShader).
    Cpu,
    /// Anything else.
    Other,
}

impl DeviceKind {
    fn of(kind: vk::PhysicalDeviceType) -> Self {
        match kind {
            vk::PhysicalDeviceType::DISCRETE_GPU => DeviceKind::DiscreteGpu,
            vk::PhysicalDeviceType::INTEGRATED_GPU => DeviceKind::IntegratedGpu,
            vk::PhysicalDeviceType::VIRTUAL_GPU => DeviceKind::VirtualGpu,
            vk::PhysicalDeviceType::CPU => DeviceKind::Cpu,
            _ => DeviceKind::Other,
        }
    }

    /// How `tbn devices` names it: "discrete GPU", "integrated GPU", "virtual GPU", "CPU" or
    /// "other".
    pub fn name(self) -> &'static str {
        match self {
            DeviceKind::DiscreteGpu => "discrete GPU",
            DeviceKind::IntegratedGpu => "integrated GPU",
            DeviceKind::VirtualGpu => "virtual GPU",
            DeviceKind::Cpu => "CPU",
            DeviceKind::Other => "other",
        }
    }
}

impl std::fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

fn kind_rank(kind: vk::PhysicalDeviceType) -> u32 {
    match kind {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

/// Collects validation messages of warning severity and above into the context's list.
unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes valid callback data for the duration of the call, and
    // `user_data` is the `Mutex` in the context's `Arc`, which outlives the messenger.
    unsafe {
        let message = if data.is_null() || (*data).p_message.is_null() {
            String::from("(no message)")
        } else {
            CStr::from_ptr((*data).p_message)
                .to_string_lossy()
                .into_owned()
        };
        let messages = &*(user_data as *const Mutex<Vec<String>>);
        if let Ok(mut list) = messages.lock() {
            list.push(format!("{severity:?}: {message}"));
        }
    }
    vk::FALSE
}

fn loader() -> Result<ash::Entry> {
    // SAFETY: loading the system Vulkan loader runs its initialisers; tbn calls it before any
    // other Vulkan use and keeps the `Entry` alive as long as anything created from it.
    unsafe { ash::Entry::load() }.map_err(|e| {
        Error::Gpu(format!(
            "no Vulkan loader (install libvulkan1 and a driver such as mesa-vulkan-drivers): {e}"
        ))
    })
}

fn create_instance(entry: &ash::Entry, validation: Validation) -> Result<ash::Instance> {
    let app = vk::ApplicationInfo::default()
        .application_name(c"tbn")
        .api_version(vk::API_VERSION_1_2);
    let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
    let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
    let enabled_features = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
    let mut features =
        vk::ValidationFeaturesEXT::default().enabled_validation_features(&enabled_features);
    let mut info = vk::InstanceCreateInfo::default().application_info(&app);
    if validation != Validation::Off {
        info = info
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
    }
    if validation == Validation::Synchronization {
        info = info.push_next(&mut features);
    }
    // SAFETY: every pointer in `info` refers to locals that live until the call returns.
    unsafe { entry.create_instance(&info, None) }.map_err(|e| {
        if validation != Validation::Off && e == vk::Result::ERROR_LAYER_NOT_PRESENT {
            Error::Gpu(
                "VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)"
                    .into(),
            )
        } else {
            Error::Gpu(format!("vkCreateInstance: {e}"))
        }
    })
}

fn describe(instance: &ash::Instance, index: usize, device: vk::PhysicalDevice) -> DeviceInfo {
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let mut maintenance3 = vk::PhysicalDeviceMaintenance3Properties::default();
    let mut properties2 = vk::PhysicalDeviceProperties2::default()
        .push_next(&mut driver)
        .push_next(&mut maintenance3);
    // SAFETY: `device` came from this instance; the output structs are valid and chained.
    unsafe { instance.get_physical_device_properties2(device, &mut properties2) };
    let properties = properties2.properties;
    let version = properties.api_version;
    DeviceInfo {
        index,
        name: properties
            .device_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        kind: DeviceKind::of(properties.device_type),
        driver: format!(
            "{} {}",
            driver
                .driver_name_as_c_str()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            driver
                .driver_info_as_c_str()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        )
        .trim()
        .to_string(),
        api_version: format!(
            "{}.{}.{}",
            vk::api_version_major(version),
            vk::api_version_minor(version),
            vk::api_version_patch(version)
        ),
        max_storage_buffer_range: properties.limits.max_storage_buffer_range,
        max_compute_work_group_count: properties.limits.max_compute_work_group_count,
        max_memory_allocation_size: maintenance3.max_memory_allocation_size,
        min_storage_buffer_offset_alignment: properties.limits.min_storage_buffer_offset_alignment,
        timestamp_period: properties.limits.timestamp_period,
        max_image_dimension_2d: properties.limits.max_image_dimension2_d,
    }
}

fn physical_devices(
    instance: &ash::Instance,
) -> Result<Vec<(vk::PhysicalDevice, DeviceInfo, vk::PhysicalDeviceType)>> {
    // SAFETY: the instance is valid.
    let devices = unsafe { instance.enumerate_physical_devices() }
        .map_err(vk_error("vkEnumeratePhysicalDevices"))?;
    Ok(devices
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            // SAFETY: `d` was just enumerated from this instance.
            let kind = unsafe { instance.get_physical_device_properties(d) }.device_type;
            (d, describe(instance, i, d), kind)
        })
        .collect())
}

/// Lists the Vulkan devices the loader sees (honours `VK_ICD_FILENAMES` / `VK_DRIVER_FILES`).
pub fn list_devices() -> Result<Vec<DeviceInfo>> {
    check_address_space_for_drivers()?;
    let entry = loader()?;
    let instance = create_instance(&entry, Validation::Off)?;
    let devices = physical_devices(&instance);
    // SAFETY: nothing created from the instance outlives this call.
    unsafe { instance.destroy_instance(None) };
    Ok(devices?.into_iter().map(|(_, info, _)| info).collect())
}

impl Context {
    /// Creates the instance, picks a device and creates its compute queue.
    pub fn new(options: &ContextOptions) -> Result<Self> {
        check_address_space_for_drivers()?;
        let entry = loader()?;
        let instance = create_instance(&entry, options.validation)?;
        let messages: Arc<Mutex<Vec<String>>> = Arc::default();
        let mut context_parts = PartialContext {
            instance: Some(instance),
            messenger: None,
        };
        let instance_ref = context_parts.instance.as_ref().expect("just created");
        if options.validation != Validation::Off {
            let debug = ash::ext::debug_utils::Instance::new(&entry, instance_ref);
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                        | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(debug_callback))
                .user_data(Arc::as_ptr(&messages) as *mut c_void);
            // SAFETY: `user_data` points into the `Arc` that the context keeps until after the
            // messenger is destroyed.
            let messenger = unsafe { debug.create_debug_utils_messenger(&info, None) }
                .map_err(vk_error("vkCreateDebugUtilsMessengerEXT"))?;
            context_parts.messenger = Some((debug, messenger));
        }
        let instance_ref = context_parts.instance.as_ref().expect("just created");
        let mut candidates = physical_devices(instance_ref)?;
        if candidates.is_empty() {
            return Err(Error::Gpu(
                "no Vulkan device (for software Vulkan install mesa-vulkan-drivers)".into(),
            ));
        }
        candidates.sort_by_key(|(_, info, kind)| (kind_rank(*kind), info.index));
        let chosen = match &options.device {
            None => candidates.first(),
            Some(wanted) => match wanted.parse::<usize>() {
                Ok(index) => candidates.iter().find(|(_, info, _)| info.index == index),
                Err(_) => candidates
                    .iter()
                    .find(|(_, info, _)| info.name.to_lowercase().contains(&wanted.to_lowercase())),
            },
        };
        let Some((physical_device, info, kind)) = chosen.cloned() else {
            let names: Vec<String> = candidates
                .iter()
                .map(|(_, i, _)| format!("{} '{}'", i.index, i.name))
                .collect();
            return Err(Error::Gpu(format!(
                "no device matches '{}' (have {})",
                options.device.as_deref().unwrap_or(""),
                names.join(", ")
            )));
        };
        // A software driver compiles shaders with LLVM inside this process and does not survive
        // an address-space limit too small for that (lavapipe crashes compiling pipelines under
        // `ulimit -v` below about 1 GiB): refuse it cleanly instead.
        if kind == vk::PhysicalDeviceType::CPU {
            if let Some(limit) = crate::memory::address_space_limit() {
                if limit < SOFTWARE_DRIVER_ADDRESS_SPACE {
                    return Err(Error::GpuOutOfMemory(format!(
                        "{}: the address-space limit ({} MiB, ulimit -v) is below the {} MiB a software Vulkan driver needs",
                        info.name,
                        limit >> 20,
                        SOFTWARE_DRIVER_ADDRESS_SPACE >> 20
                    )));
                }
            }
        }
        // SAFETY: the physical device belongs to this instance.
        let families =
            unsafe { instance_ref.get_physical_device_queue_family_properties(physical_device) };
        let queue_family = families
            .iter()
            .enumerate()
            .filter(|(_, f)| {
                f.queue_flags.contains(vk::QueueFlags::COMPUTE)
                    && (!options.graphics || f.queue_flags.contains(vk::QueueFlags::GRAPHICS))
            })
            .max_by_key(|(_, f)| {
                (
                    f.timestamp_valid_bits > 0,
                    !f.queue_flags.contains(vk::QueueFlags::GRAPHICS),
                )
            })
            .map(|(i, _)| i as u32)
            .ok_or_else(|| Error::Gpu(format!("{} has no compute queue", info.name)))?;
        let timestamps = families[queue_family as usize].timestamp_valid_bits > 0;
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let device_info = vk::DeviceCreateInfo::default().queue_create_infos(&queue_info);
        // SAFETY: the physical device belongs to this instance.
        let properties = unsafe { instance_ref.get_physical_device_properties(physical_device) };
        super::core::check_support(&properties)?;
        // SAFETY: the create info refers to locals alive during the call.
        let device = unsafe { instance_ref.create_device(physical_device, &device_info, None) }
            .map_err(vk_error("vkCreateDevice"))?;
        // SAFETY: the family was requested with one queue in the create info.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };
        let (instance, messenger) = context_parts.take();
        Ok(Context {
            _entry: entry,
            instance,
            messenger,
            messages,
            physical_device,
            device,
            queue,
            queue_family,
            timestamps,
            info,
        })
    }

    /// The device in use.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// The logical device (owned by the context).
    pub(crate) fn device(&self) -> &ash::Device {
        &self.device
    }

    /// The instance (owned by the context).
    pub(crate) fn instance(&self) -> &ash::Instance {
        &self.instance
    }

    /// The physical device in use.
    pub(crate) fn physical_device(&self) -> vk::PhysicalDevice {
        self.physical_device
    }

    /// The compute queue.
    pub(crate) fn queue(&self) -> vk::Queue {
        self.queue
    }

    /// The compute queue's family index.
    pub(crate) fn queue_family(&self) -> u32 {
        self.queue_family
    }

    /// Nanoseconds per timestamp tick, or `None` when the queue cannot write timestamps.
    pub(crate) fn timestamp_period(&self) -> Option<f32> {
        self.timestamps.then_some(self.info.timestamp_period)
    }

    /// A handle on the validation messages that stays readable after the context is dropped,
    /// to check that teardown itself was clean (leaked objects are reported at vkDestroyDevice).
    pub(crate) fn messages(&self) -> Arc<Mutex<Vec<String>>> {
        Arc::clone(&self.messages)
    }

    /// Takes the validation messages collected so far.
    pub fn take_messages(&self) -> Vec<String> {
        self.messages
            .lock()
            .map(|mut m| std::mem::take(&mut *m))
            .unwrap_or_default()
    }
}

/// Destroys the instance (and messenger) if `Context::new` fails halfway.
struct PartialContext {
    instance: Option<ash::Instance>,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
}

impl PartialContext {
    fn take(
        &mut self,
    ) -> (
        ash::Instance,
        Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    ) {
        (
            self.instance.take().expect("taken once"),
            self.messenger.take(),
        )
    }
}

impl Drop for PartialContext {
    fn drop(&mut self) {
        // SAFETY: only reached on an error path, when nothing else was created from these.
        unsafe {
            if let Some((debug, messenger)) = self.messenger.take() {
                debug.destroy_debug_utils_messenger(messenger, None);
            }
            if let Some(instance) = self.instance.take() {
                instance.destroy_instance(None);
            }
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: everything tbn created on the device is destroyed before the context (the
        // pipelines borrow it); waiting for idle makes sure no work is in flight.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_device(None);
            if let Some((debug, messenger)) = self.messenger.take() {
                debug.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}
