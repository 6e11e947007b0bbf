"""Reading and writing files outside QGIS: vector and ``x y z`` input, the streaming source,
GeoPackage and GeoTIFF output."""
