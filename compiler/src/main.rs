//! The `dafc` command line.

/// Large blocks on transparent huge pages (see `dafc_runtime::alloc`; `DAFC_HUGE_PAGES=0` turns
/// it off).
#[global_allocator]
static ALLOC: dafc_runtime::HugePageAlloc = dafc_runtime::HugePageAlloc;

fn main() {
    if std::env::var_os("DAFC_HUGE_PAGES").is_some_and(|v| v == "0") {
        dafc_runtime::alloc::set_huge_pages(false);
    }
    std::process::exit(dafc::cli::main());
}
