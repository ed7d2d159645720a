"""evacgym.agents"""
