"""The GNSS receivers: line splitting, the NMEA (Duro and other low-cost receivers) and NovAtel
ASCII decoders with their outcome counts, a log's check (``vinenav gnss --check``), and the
sources a receiver is read from (serial port, TCP, a file played back).
"""
