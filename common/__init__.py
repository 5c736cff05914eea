"""The bottom layer every package of the project may import; it imports nothing of the project.

* `common.errors`   the whole error hierarchy (`BenchError` and every subclass; `SafetyKind`);
* `common.jsonsafe` `json_safe(obj)`: one documented conversion of any value to JSON types;
* `common.files`    `atomic_write(path)` / `write_text_atomic` / `write_bytes_atomic`: a file is
  replaced whole or not at all.
"""
